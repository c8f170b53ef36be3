"""Train, distill and ship the default checkpoints: MR-SAC teachers for each team size and their students.

    python -m mjexplore.learning.ship --work runs/ship [--teams 3 4 5] [--variants 6 1]
    python -m mjexplore.learning.ship --dagger-runs runs/dagger-3robots runs/dagger-4robots
    python -m mjexplore.learning.ship --dmedrl-runs runs/dmedrl-3 runs/dmedrl-4 runs/dmedrl-5

The second form ships students trained by imitation (`mjexplore train dagger`, docs/imitation.md) in place of
the distilled ones of the same variant and team size; the third, DME-DRL actors (`mjexplore train dmedrl`,
docs/dmedrl.md) as ``dmedrl-{n}robots.pt``.

Per team size n, each stage in its own folder under ``--work``, each resumable (run the same command again
after an interruption: finished stages are skipped, an interrupted one resumes from its last checkpoint):

1. ``teacher-{n}robots``: ``--teacher-config`` with ``robots: n`` (kinematic backend: demonstrations,
   behaviour cloning, MR-SAC).
2. ``physics-{n}robots``: a short MR-SAC stage on the physics backend that starts from stage 1's learner
   (``init_checkpoint``) and validates on physics; skipped with ``--physics-steps 0``.
3. ``student-v{v}-{n}robots``: each Table 1 variant distilled (``--student-config``) from the last stage's best
   actor on stage 1's records.
4. The best actor and students are copied to ``--out`` (``checkpoints/``) as ``mrsac-{n}robots.pt`` and
   ``student-v{v}-{n}robots.pt``, each with a JSON card; ``MODEL_CARD.md`` describes them all.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import torch

from mjexplore.errors import MjexploreError, error_line
from mjexplore.fileio import atomic_write_bytes, atomic_write_json, atomic_write_text
from mjexplore.learning.config import SacConfig, changed_keys, load_config, procedural_maps_list
from mjexplore.learning.distill import DistillConfig, distill, read_config
from mjexplore.learning.csvlog import read_rows
from mjexplore.learning.dagger import iteration_checkpoint, labels_collected
from mjexplore.policies.checkpoint import save_checkpoint
from mjexplore.learning.train_sac import BEST, CHECKPOINT, EXECUTION_KEYS, train


@dataclass(frozen=True)
class ShipPlan:
    """What to train and where."""

    work: Path
    out: Path = Path("mjexplore/checkpoints")
    teams: tuple[int, ...] = (3, 4, 5)
    variants: tuple[int, ...] = (6, 1)
    """Table 1 student variants: 6 is the paper's choice, 1 the smallest."""
    teacher_config: Path = Path("mjexplore/learning/configs/teacher.yaml")
    physics_steps: int = 150
    """Decisions of the physics stage (0: ship the kinematic teacher)."""
    student_config: Path = Path("mjexplore/learning/configs/student.yaml")


def _done(run: Path, config: dict | None = None) -> bool:
    """Whether ``run`` finished; a finished run made with another config is an error, not silently reused."""
    if not (run / "summary.json").exists():
        return False
    if config is not None:
        saved = SacConfig.stored_dict(json.loads((run / "config.json").read_text()))
        changed = changed_keys({k: v for k, v in saved.items() if k in config and k not in EXECUTION_KEYS},
                               {k: v for k, v in config.items() if k not in EXECUTION_KEYS})
        if changed:
            raise MjexploreError(f"{run}: finished with another config ({', '.join(changed)}); "
                                 "use another --work folder or remove it")
    return True


def _ship_file(src: Path, dst: Path) -> None:
    """Copy atomically: an interrupted copy never leaves a truncated checkpoint in ``checkpoints/``."""
    atomic_write_bytes(dst, src.read_bytes())


def _hardware() -> str:
    return f"{platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}" + (
        f", {torch.cuda.get_device_name(0)}" if torch.cuda.is_available() else ", no GPU")


def _train_stage(config: SacConfig, run: Path) -> None:
    """Train or resume one stage. `train` refuses to start in a non-empty folder; a stage folder without a checkpoint
    is one whose start was interrupted before its first checkpoint: nothing in it to keep, so it starts again."""
    resume = (run / CHECKPOINT).exists()
    if not resume and run.is_dir():
        shutil.rmtree(run)
    train(config, run, resume=resume)


def train_teacher(plan: ShipPlan, n: int) -> tuple[Path, list[Path]]:
    """Stages 1 and 2 for a team of ``n``; returns the shipped actor's file and the stage folders."""
    base = dataclasses.replace(load_config(plan.teacher_config), robots=n)
    stage1 = plan.work / f"teacher-{n}robots"
    if not _done(stage1, base.to_dict()):
        _train_stage(base, stage1)
    if plan.physics_steps <= 0:
        return stage1 / BEST, [stage1]
    physics = dataclasses.replace(
        base, env=dataclasses.replace(base.env, backend="physics"), init_checkpoint=str(stage1 / CHECKPOINT), demo_planner="", demo_episodes=0,
        bc_updates=0, bc_weight=0.0, total_env_steps=plan.physics_steps, eval_every=max(base.eval_every // 3, 1))
    stage2 = plan.work / f"physics-{n}robots"
    if not _done(stage2, physics.to_dict()):
        _train_stage(physics, stage2)
    return stage2 / BEST, [stage1, stage2]


def distill_students(plan: ShipPlan, n: int, teacher: Path, records: Path) -> dict[int, Path]:
    config: DistillConfig = read_config(plan.student_config)
    out = {}
    for v in plan.variants:
        run = plan.work / f"student-v{v}-{n}robots"
        if not _done(run):
            distill(teacher, records, v, run, config, resume=(run / CHECKPOINT).exists(), progress=True)
        out[v] = run / "best.pt"
    return out


def _teacher_card(n: int, shipped: Path, stages: list[Path]) -> dict:
    card = {"kind": "mrsac", "robots": n, "file": shipped.name, "hardware": _hardware(), "stages": []}
    for run in stages:
        summary = json.loads((run / "summary.json").read_text())
        cfg = json.loads((run / "config.json").read_text())
        stored = SacConfig.stored_dict(cfg)
        card["stages"].append({
            "folder": run.name, "backend": stored["env"]["explore"]["backend"], "config": cfg,
            "maps": list(SacConfig(**stored).training_maps()),
            "episodes": summary["episodes"], "env_steps": summary["env_steps"], "updates": summary["updates"],
            "wall_time_s": summary["wall_time_s"], "seed": cfg["seed"],
            "validation_curve": [{k: r[k] for k in ("env_steps", "updates", "completion_time_s", "coverage")}
                                 for r in read_rows(run / "eval_log.csv")],
            "imitation_updates": len(read_rows(run / "bc_log.csv")),
            "training_curve": [{k: r[k] for k in ("env_steps", "episode_reward", "completion_time_s", "coverage")}
                               for r in read_rows(run / "train_log.csv")],
        })
    state = torch.load(stages[-1] / BEST, map_location="cpu", weights_only=True)
    card["validation"] = state.get("validation", {})
    return card


def _student_card(n: int, v: int, shipped: Path, run: Path, teacher_file: str) -> dict:
    summary = json.loads((run / "summary.json").read_text())
    cfg = json.loads((run / "config.json").read_text())
    return {"kind": "student", "robots": n, "variant": v, "file": shipped.name, "teacher": teacher_file,
            "hardware": _hardware(), "distill_config": cfg["distill_config"], "student_config": cfg["student_config"],
            "epochs": summary["epochs"], "best_epoch": summary["best_epoch"],
            "best_validation_completion_time_s": summary["best_completion_time_s"],
            "wall_time_s": summary["wall_time_s"], "seed": cfg["distill_config"]["seed"],
            "validation_curve": [{k: r[k] for k in ("epoch", "train_loss", "train_accuracy", "val_completion_time_s")}
                                 for r in read_rows(run / "distill_log.csv")]}


def dagger_card(run: Path, shipped: Path, iteration: int | None = None) -> dict:
    """The card of the students of the DAgger run in ``run`` (finished, or stopped after some iterations: its log,
    data and ``best.pt`` say how far it got), shipped as ``shipped``; ``iteration``: the weights shipped are that
    iteration's (chosen on more missions than the run's validation), not ``best.pt``."""
    cfg = json.loads((run / "config.json").read_text())
    dc = cfg["dagger_config"]
    rows = read_rows(run / "dagger_log.csv")
    best = torch.load(run / "best.pt", map_location="cpu", weights_only=True)
    iterations = int(rows[-1]["iteration"]) if rows else 0
    expert_path = run / "expert_validation.json"  # absent where the run did not score its expert
    expert = json.loads(expert_path.read_text()) if expert_path.exists() else {"completion_s": None}
    procedural = procedural_maps_list(dc.get("procedural_maps", 0))
    network = ({"kind": "mrsac", "actor_config": cfg["actor_config"]} if dc.get("network") == "teacher" else
               {"kind": "student", "variant": dc["variant"], "student_config": cfg["student_config"]})
    return {**network, "trainer": "dagger", "robots": dc["robots"],
            "file": shipped.name, "expert": dc["expert"], "hardware": _hardware(), "dagger_config": dc,
            **({"starts_from": cfg["starts_from"]} if "starts_from" in cfg else {}),
            "maps": list(dc["maps"]) + procedural,
            "iterations": iterations, "best_iteration": int(best["best"]["iteration"]),
            **({"shipped_iteration": iteration,
                "shipped_validation_completion_time_s": float(rows[iteration - 1]["val_completion_s"]),
                # What those weights learned from: the run's first ``iteration`` chunks and updates.
                "shipped_decisions_labelled": labels_collected(run, iteration),
                "shipped_updates": sum(int(r["updates"]) for r in rows[:iteration])}
               if iteration is not None else {}),
            "decisions_labelled": labels_collected(run, iterations),
            "episodes": iterations * dc["episodes_per_iteration"],
            "updates": sum(int(r["updates"]) for r in rows),
            "wall_time_s": _wall_time_over_resumes(rows),
            "best_validation_completion_time_s": float(best["best"]["score"]),
            "expert_validation_completion_time_s": expert["completion_s"], "seed": dc["seed"],
            "validation_curve": [{"epoch": r["iteration"], "train_loss": r["train_loss"],
                                  "train_accuracy": r["train_accuracy"], "val_completion_time_s": r["val_completion_s"]}
                                 for r in rows]}


def _wall_time_over_resumes(rows: list[dict]) -> float:
    """A run's wall time from its log, whose clock each resumed process restarts from zero: a row whose clock is
    below the previous row's plus its own phases (collection, training, validation) began a new process."""
    total, before = 0.0, 0.0
    for r in rows:
        clock = float(r["wall_time_s"])
        phases = float(r["collect_s"]) + float(r["train_s"]) + float(r["validate_s"])
        if clock < before + phases - 1.0:
            total += before
        before = clock
    return round(total + before, 1)


def dagger_run_spec(spec: str | Path) -> tuple[Path, int | None]:
    """``RUN`` (its ``best.pt``) or ``RUN@N`` (the weights it kept after iteration N; the last ``@`` of the last
    path part counts)."""
    text = str(spec).rstrip("/")
    if "@" not in Path(text).name:
        return Path(text), None
    folder, _, n = text.rpartition("@")
    if not n.isdecimal() or int(n) < 1:
        raise MjexploreError(f"{text}: RUN@N names iteration N >= 1 of a DAgger run, got {n!r}")
    return Path(folder), int(n)


def ship_dagger(runs: list[Path | str], out: Path) -> list[dict]:
    """Ship each DAgger run's ``best.pt`` (``RUN@N``: its iteration N's weights) as
    ``student-v{variant}-{n}robots.pt`` (a teacher run's as ``mrsac-{n}robots.pt``) with its card."""
    cards = []
    for spec in runs:
        run, iteration = dagger_run_spec(spec)
        if not (run / "best.pt").exists() or not (run / "dagger_log.csv").exists():
            raise MjexploreError(f"{run}: not a DAgger run with a finished iteration (no best.pt or dagger_log.csv)")
        weights = run / "best.pt" if iteration is None else iteration_checkpoint(run, iteration)
        if iteration is not None:
            logged = len(read_rows(run / "dagger_log.csv"))
            if iteration > logged or not weights.exists():
                raise MjexploreError(f"{weights}: the run kept no weights of iteration {iteration} "
                                     f"(its log has {logged} iterations)")
        dc = json.loads((run / "config.json").read_text())["dagger_config"]
        teacher = dc.get("network") == "teacher"
        name = f"mrsac-{dc['robots']}robots" if teacher else f"student-v{dc['variant']}-{dc['robots']}robots"
        payload = torch.load(weights, map_location="cpu", weights_only=True)
        if not teacher and dc.get("shared", True) and not payload.get("shared") and len(payload["students"]) > 1:
            # Runs of before "shared" stored the one network once per robot: ship it once.
            payload = payload | {"students": payload["students"][:1], "shared": True}
        cards.append(_ship_with_card(out, name, payload,
                                     lambda shipped, run=run, it=iteration: dagger_card(run, shipped, it)))
    write_model_card(out)
    return cards


def dmedrl_card(run: Path, shipped: Path) -> dict:
    """The card of the DME-DRL run in ``run`` (finished or stopped: its log and ``best.pt`` say how far it got),
    shipped as ``shipped``."""
    cfg = json.loads((run / "config.json").read_text())
    rows = read_rows(run / "dmedrl_log.csv")
    best = torch.load(run / "best.pt", map_location="cpu", weights_only=True)
    validation = best.get("validation") or {}
    return {"kind": "dmedrl", "robots": cfg["robots"], "file": shipped.name, "hardware": _hardware(),
            "train_config": cfg, "maps": list(cfg["maps"]) + procedural_maps_list(cfg.get("procedural_maps", 0)),
            "episodes": int(rows[-1]["episode"]) if rows else 0,
            "decisions": sum(int(r["decisions"]) for r in rows), "updates": int(rows[-1]["updates"]) if rows else 0,
            "wall_time_s": float(rows[-1]["wall_time_s"]) if rows else 0.0,
            "best_episode": validation.get("episode"),
            "best_validation_completion_time_s": validation.get("mean_completion_time_s"), "seed": cfg["seed"],
            "validation_curve": [{"episode": r["episode"], "updates": r["updates"],
                                  "val_completion_time_s": r["val_completion_s"]}
                                 for r in rows if r["val_completion_s"] != ""]}


def ship_dmedrl(runs: list[Path], out: Path) -> list[dict]:
    """Ship each DME-DRL run's ``best.pt`` (the actor) as ``dmedrl-{n}robots.pt`` with its card."""
    cards, teams = [], {}
    for run in runs:
        if not (run / "best.pt").exists() or not (run / "dmedrl_log.csv").exists():
            raise MjexploreError(f"{run}: not a DME-DRL run with a finished episode (no best.pt or dmedrl_log.csv)")
        robots = json.loads((run / "config.json").read_text())["robots"]
        if robots in teams:
            raise MjexploreError(f"{run}: a second run for {robots} robots (after {teams[robots]}); ship one per team")
        teams[robots] = run
        payload = torch.load(run / "best.pt", map_location="cpu", weights_only=True)
        cards.append(_ship_with_card(out, f"dmedrl-{robots}robots", payload,
                                     lambda shipped, run=run: dmedrl_card(run, shipped)))
    write_model_card(out)
    return cards


def _ship_with_card(out: Path, name: str, payload: dict, card_of) -> dict:
    """``payload`` saved as ``out/name.pt`` and its card (``card_of(that path)``) as ``out/name.json``."""
    save_checkpoint(out / f"{name}.pt", payload)
    card = card_of(out / f"{name}.pt")
    atomic_write_json(out / f"{name}.json", card)
    return card


def write_model_card(out: Path) -> None:
    """``MODEL_CARD.md`` from every card in ``out``, so that shipping some checkpoints keeps the others' sections."""
    every = [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]
    atomic_write_text(out / "MODEL_CARD.md", model_card([c for c in every if c.get("kind")]))


def _shipped(card: dict) -> str:
    """The card's note on weights shipped from an iteration other than the run's best on validation."""
    if "shipped_iteration" not in card:
        return ""
    learned = (f", trained on {card['shipped_decisions_labelled']} decisions in {card['shipped_updates']} updates"
               if "shipped_updates" in card else "")
    return (f"; shipped: iteration {card['shipped_iteration']}, "
            f"{_time(card['shipped_validation_completion_time_s'])} s on validation{learned}")


def _time(value) -> str:
    """A validation completion time for the card: "unfinished" for an episode that hit a limit."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return "unfinished"
    return "unfinished" if v != v else f"{v:.0f}"


def model_card(cards: list[dict]) -> str:
    """``MODEL_CARD.md``: one section per shipped checkpoint, from the JSON cards."""
    lines = ["# Shipped checkpoints", "",
             "Written by `python -m mjexplore.learning.ship` (see its docstring for the stages); each `.pt` has a `.json` card",
             "with the full configs and validation curves. `--planner mrsac` / `--planner student` / `--planner dmedrl`",
             "pick `mrsac-{n}robots.pt` / `student-v1-{n}robots.pt` / `dmedrl-{n}robots.pt` for a team of n.",
             "Validation: seeded episodes on the validation maps (DME-DRL's actors draw their sectors, as its planner",
             "does); \"unfinished\" (or the time limit, for students) marks an episode that hit its time or decision",
             "limit. The hardware is the shipping machine's. `docs/results.md` compares them with the classic planners.",
             ""]
    for c in cards:
        if c.get("trainer") == "dagger":
            curve = ", ".join(_time(r["val_completion_time_s"]) for r in c["validation_curve"])
            expert_s = c["expert_validation_completion_time_s"]
            what = ("MR-SAC teacher (the centralised actor) with feature layers" if c["kind"] == "mrsac"
                    else f"student variant {c['variant']} with feature layers")
            lines += [f"## {c['file']} — {what}, {c['robots']} robots",
                      "",
                      f"- imitates `{c['expert']}` by DAgger (docs/imitation.md): {c['iterations']} iterations "
                      f"(best on validation {c['best_iteration']}{_shipped(c)}), {c['episodes']} episodes, "
                      f"{c['decisions_labelled']} decisions "
                      f"labelled, {c['updates']} updates, {c['wall_time_s']:.0f} s wall on {c['hardware']}, "
                      f"seed {c['seed']}",
                      f"- maps: {', '.join(c['maps'])}",
                      f"- validation completion time per iteration (s): {curve}; the expert's: "
                      f"{'not scored' if expert_s is None else _time(expert_s)}"]
        elif c["kind"] == "mrsac":
            lines += [f"## {c['file']} — MR-SAC teacher, {c['robots']} robots", "",
                      f"- hardware: {c['hardware']}",
                      f"- validation: {c['validation']}"]
            for s in c["stages"]:
                curve = ", ".join(_time(r["completion_time_s"]) for r in s["validation_curve"])
                demos = s["config"].get("demo_episodes", 0)
                demo_text = f"{demos} demonstration episodes of `{s['config']['demo_planner']}`, " if demos else ""
                lines += [f"- stage `{s['folder']}` ({s['backend']}): maps {', '.join(s['maps'])}; {demo_text}"
                          f"{s['episodes']} episodes, {s['env_steps']} decisions, {s['imitation_updates']} imitation + "
                          f"{s['updates']} MR-SAC updates, {s['wall_time_s']:.0f} s wall, seed {s['seed']}; "
                          f"validation completion times (s): {curve or 'none'}"]
        elif c["kind"] == "dmedrl":
            curve = ", ".join(f"{r['episode']}: {_time(r['val_completion_time_s'])}" for r in c["validation_curve"])
            lines += [f"## {c['file']} — DME-DRL (the paper's learned baseline), {c['robots']} robots", "",
                      f"- MADDPG on the event world (docs/dmedrl.md): {c['episodes']} episodes, {c['decisions']} "
                      f"decisions, {c['updates']} updates, {c['wall_time_s']:.0f} s wall on {c['hardware']}, "
                      f"seed {c['seed']}; best.pt from "
                      f"{'episode ' + str(c['best_episode']) if c['best_episode'] else 'the last episode (no validation)'}",
                      f"- maps: {', '.join(c['maps'])}",
                      f"- validation ({', '.join(c['train_config']['validation_maps'])}) mean completion time by "
                      f"episode (s): {curve or 'none'}"]
        else:
            curve = ", ".join(_time(r["val_completion_time_s"]) for r in c["validation_curve"])
            lines += [f"## {c['file']} — student variant {c['variant']}, {c['robots']} robots", "",
                      f"- distilled from `{c['teacher']}`, {c['epochs']} epochs (best {c['best_epoch']}), "
                      f"{c['wall_time_s']:.0f} s wall on {c['hardware']}, seed {c['seed']}",
                      f"- validation completion time per epoch (s): {curve}"]
        lines.append("")
    return "\n".join(lines)


def ship(plan: ShipPlan) -> list[dict]:
    plan.out.mkdir(parents=True, exist_ok=True)
    cards = []
    for n in plan.teams:
        best, stages = train_teacher(plan, n)
        if not best.exists():
            raise MjexploreError(f"{best}: the teacher run has no best.pt (set eval_every in {plan.teacher_config})")
        name = f"mrsac-{n}robots.pt"
        _ship_file(best, plan.out / name)
        card = _teacher_card(n, plan.out / name, stages)
        atomic_write_json(plan.out / f"mrsac-{n}robots.json", card)
        cards.append(card)
        for v, path in distill_students(plan, n, best, stages[0]).items():
            sname = f"student-v{v}-{n}robots.pt"
            _ship_file(path, plan.out / sname)
            scard = _student_card(n, v, plan.out / sname, path.parent, name)
            atomic_write_json(plan.out / f"student-v{v}-{n}robots.json", scard)
            cards.append(scard)
        write_model_card(plan.out)
    return cards


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjexplore.learning.ship", description=__doc__.split("\n")[0])
    ap.add_argument("--work", type=Path, default=None, help="folder of the training runs (resumed if present)")
    ap.add_argument("--dagger-runs", nargs="+", default=None, metavar="DIR[@N]",
                    help="instead: ship the students of these finished `mjexplore train dagger` runs (DIR@N: the "
                         "weights of iteration N instead of best.pt)")
    ap.add_argument("--dmedrl-runs", type=Path, nargs="+", default=None, metavar="DIR",
                    help="instead: ship the actors of these `mjexplore train dmedrl` runs (one per team size)")
    ap.add_argument("--out", type=Path, default=ShipPlan.out, help="where the checkpoints go (default: mjexplore/checkpoints)")
    ap.add_argument("--teams", type=int, nargs="+", default=list(ShipPlan.teams))
    ap.add_argument("--variants", type=int, nargs="+", default=list(ShipPlan.variants))
    ap.add_argument("--teacher-config", type=Path, default=ShipPlan.teacher_config)
    ap.add_argument("--physics-steps", type=int, default=ShipPlan.physics_steps)
    ap.add_argument("--student-config", type=Path, default=ShipPlan.student_config)
    ns = ap.parse_args(argv)
    if ns.dagger_runs or ns.dmedrl_runs:
        try:
            cards = ship_dagger(ns.dagger_runs, ns.out) if ns.dagger_runs else ship_dmedrl(ns.dmedrl_runs, ns.out)
        except MjexploreError as exc:
            print(f"mjexplore.learning.ship: error: {error_line(exc)}", file=sys.stderr)
            return 2
        print(json.dumps([{k: c[k] for k in ("file", "robots", "kind")} for c in cards]))
        return 0
    if ns.work is None:
        ap.error("--work is required (or --dagger-runs, --dmedrl-runs)")
    plan = ShipPlan(work=ns.work, out=ns.out, teams=tuple(ns.teams), variants=tuple(ns.variants),
                    teacher_config=ns.teacher_config, physics_steps=ns.physics_steps, student_config=ns.student_config)
    try:
        cards = ship(plan)
    except MjexploreError as exc:
        print(f"mjexplore.learning.ship: error: {error_line(exc)}", file=sys.stderr)
        return 2
    print(json.dumps([{k: c[k] for k in ("file", "robots", "kind")} for c in cards]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
