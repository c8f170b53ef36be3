"""The ``mjexplore`` command line. Bad input ends in one line on stderr and exit status 2, never a traceback."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

import mjexplore  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from mjexplore.app.cli_args import add_dataclass_args, dataclass_from_args
from mjexplore.errors import MjexploreError, error_line
from mjexplore.sim.lidar import LidarNoise
from mjexplore.world.lidar import LidarConfig
from mjexplore.maps.mesh import MeshSliceConfig
from mjexplore.world.robot import RobotParams
from mjexplore.sim.physics import SimConfig
from mjexplore.sim import BACKENDS
from mjexplore.sim.event import EventConfig
from mjexplore.sim.kinematic import KinematicConfig
from mjexplore.validation import integer, positive
from mjexplore.viz.scene import VIEWS, SceneStyle
from mjexplore.world.builder import WorldConfig


def _add_world_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("map", metavar="MAP", help="map file, bundled map name (e.g. room-64-64-8), or maze:SEED / rooms:SEED / hall:SEED")
    p.add_argument("--robots", type=int, default=1, help="number of robots (0-8)")
    p.add_argument("--seed", type=int, default=0, help="seed for start poses and noise")
    p.add_argument("--cell-size", type=float, default=None, metavar="M",
                   help="metres per map cell (default: 1.0; a ROS YAML's resolution; 0.25 for a mesh)")
    add_dataclass_args(p, WorldConfig, "world")
    add_dataclass_args(p, RobotParams, "robot")
    add_dataclass_args(p, LidarConfig, "lidar")
    add_dataclass_args(p, MeshSliceConfig, "mesh", title="building mesh MAP (.obj, .stl, .glb, .gltf, .ply) options")


def _add_noise_args(p: argparse.ArgumentParser) -> None:
    add_dataclass_args(p, LidarNoise, "lidar-noise")


def _check_cell_size(ns: argparse.Namespace) -> None:
    """Refuse a bad --cell-size; say on stderr when it overrides a ROS YAML's own resolution."""
    from mjexplore.maps.loaders import ros_yaml_resolution_m

    if ns.cell_size is None:
        return
    if not (np.isfinite(ns.cell_size) and ns.cell_size > 0):
        raise MjexploreError(f"--cell-size must be a positive number of metres, got {ns.cell_size}")
    declared = ros_yaml_resolution_m(ns.map)
    if declared is not None and declared != ns.cell_size:
        print(f"mjexplore: note: --cell-size {ns.cell_size:g} overrides {Path(ns.map).name}'s resolution "
              f"{declared:g} m", file=sys.stderr)


def _build_world(ns: argparse.Namespace):
    from mjexplore.maps.catalog import resolve_map
    from mjexplore.world.builder import build_world

    _check_cell_size(ns)
    try:
        mesh = dataclass_from_args(ns, MeshSliceConfig, "mesh")
    except ValueError as exc:
        raise MjexploreError(str(exc)) from None
    grid = resolve_map(ns.map, cell_size_m=ns.cell_size, mesh=mesh)
    try:
        configs = dict(
            config=dataclass_from_args(ns, WorldConfig, "world"),
            robot=dataclass_from_args(ns, RobotParams, "robot"),
            lidar=dataclass_from_args(ns, LidarConfig, "lidar"),
        )
    except ValueError as exc:
        raise MjexploreError(str(exc)) from None
    return build_world(grid, ns.robots, seed=ns.seed, **configs)


def _sim_config(ns: argparse.Namespace) -> SimConfig:
    try:
        return SimConfig(lidar_noise=dataclass_from_args(ns, LidarNoise, "lidar_noise"))
    except ValueError as exc:
        raise MjexploreError(str(exc)) from None


def cmd_world(ns: argparse.Namespace) -> int:
    from mjexplore.world.mesh import check_mesh_path, save_world_mesh

    if ns.save_mesh:
        check_mesh_path(ns.save_mesh)  # before the world is built
    world = _build_world(ns)
    summary = world.summary()
    if ns.save_mesh:
        save_world_mesh(world, ns.save_mesh)
        summary["mesh"] = str(ns.save_mesh)
    if ns.save_xml:
        from mjexplore.fileio import atomic_write_text

        atomic_write_text(ns.save_xml, world.to_xml())
        summary["xml"] = str(ns.save_xml)
    print(json.dumps(summary))
    return 0


def cmd_bench_sim(ns: argparse.Namespace) -> int:
    from mjexplore.app.bench import bench_sim, one_core

    if not (np.isfinite(ns.seconds) and ns.seconds > 0):
        raise MjexploreError(f"--seconds must be a positive number, got {ns.seconds}")
    if ns.robots < 1:
        raise MjexploreError(f"--robots must be at least 1, got {ns.robots}")
    if ns.repeats < 1:
        raise MjexploreError(f"--repeats must be at least 1, got {ns.repeats}")
    world = _build_world(ns)
    with one_core():
        result = bench_sim(world, seconds=ns.seconds, seed=ns.seed, repeats=ns.repeats)
    print(json.dumps(result.to_dict()))
    return 0


def _check_output_folder(flag: str, value: Path, folder: Path, files: tuple[str, ...]) -> None:
    """Create ``folder`` (where ``flag value`` writes ``files``) and write a scratch file in it now, and see
    that none of ``files`` is a folder: a mission must not run for minutes into a place that cannot hold its
    results."""
    if folder.exists() and not folder.is_dir():
        raise MjexploreError(f"{flag} {value}: {folder} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".mjexplore-write-check-"):
            pass
    except OSError as exc:
        raise MjexploreError(f"{flag} {value}: cannot write to {folder} ({exc.strerror or exc})") from None
    for name in files:
        if (folder / name).is_dir():
            raise MjexploreError(f"{flag} {value}: {folder / name} is a folder, so the file {name} cannot be written")


def cmd_demo(ns: argparse.Namespace) -> int:
    from mjexplore.app.demo import run_demo

    positive(ns.seconds, "--seconds")
    integer(ns.size, "--size", minimum=1)
    _check_output_folder("--out", ns.out, Path(ns.out), ("world.png", "summary.json"))
    world = _build_world(ns)
    result = run_demo(world, ns.seconds, Path(ns.out), seed=ns.seed, sim_config=_sim_config(ns), size_px=ns.size)
    print(json.dumps({"picture": str(result.picture), "summary": str(result.summary),
                      "sim_time_s": round(result.sim_time_s, 3), "distance_m": result.distance_m,
                      "collisions": result.collisions}))
    return 0


def _parse_xy(text: str, flag: str, allow_yaw: bool = False) -> tuple[float, ...]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) not in ((2, 3) if allow_yaw else (2,)) or not all(map(np.isfinite, values)):
        shape = "X,Y[,YAW] in metres (YAW in radians)" if allow_yaw else "X,Y in metres"
        raise MjexploreError(f"{flag} must be {shape}, got {text!r}")
    return values


def cmd_goto(ns: argparse.Namespace) -> int:
    from mjexplore.app.goto import goto
    from mjexplore.world.spawn import Pose2D

    start = _parse_xy(ns.start, "--start", allow_yaw=True)
    goal = _parse_xy(ns.goal, "--goal")
    positive(ns.time_limit, "--time-limit")
    ns.robots = 1
    from mjexplore.maps.catalog import resolve_map
    from mjexplore.world.builder import build_world

    _check_cell_size(ns)
    grid = resolve_map(ns.map, cell_size_m=ns.cell_size)
    try:
        robot = dataclass_from_args(ns, RobotParams, "robot")
        world = build_world(grid, 1, poses=[Pose2D(start[0], start[1], start[2] if len(start) == 3 else 0.0)],
                            config=dataclass_from_args(ns, WorldConfig, "world"), robot=robot,
                            lidar=dataclass_from_args(ns, LidarConfig, "lidar"))
    except ValueError as exc:
        raise MjexploreError(str(exc)) from None
    result = goto(world, goal, seed=ns.seed, time_limit_s=ns.time_limit, sim_config=_sim_config(ns))
    print(json.dumps(result.to_dict()))
    return 0


def cmd_explore(ns: argparse.Namespace) -> int:
    import dataclasses

    from mjexplore.mission.comm import CommConfig
    from mjexplore.mission.runner import Exploration, ExploreConfig, explore
    from mjexplore.fileio import atomic_write_json
    from mjexplore.mapping import OccupancyConfig
    from mjexplore.maps.loaders import ros_yaml_resolution_m
    from mjexplore.policies.registry import make_selector

    from mjexplore.policies.registry import LEARNED

    if ns.checkpoint is not None and ns.planner not in LEARNED:
        raise MjexploreError(f"--checkpoint applies to learned planners ({', '.join(LEARNED)}), not {ns.planner!r}")
    kwargs = {"checkpoint": ns.checkpoint} if ns.checkpoint is not None else {}
    selector = make_selector(ns.planner, **kwargs)  # an unknown name fails before the world is built
    if ns.time_limit is not None and not (np.isfinite(ns.time_limit) and ns.time_limit > 0):
        raise MjexploreError(f"--time-limit must be a positive number of seconds, got {ns.time_limit}")
    if ns.robots < 1:
        raise MjexploreError(f"--robots must be at least 1 to explore, got {ns.robots}")
    if ns.video is not None and ns.video.suffix.lower() != ".mp4":
        raise MjexploreError(f"--video must name an .mp4 file, got {ns.video}")
    positive(ns.frame_period, "--frame-period")
    integer(ns.frame_size, "--frame-size", minimum=16)  # the video's sides are multiples of 16 pixels
    _check_output_folder("--out", ns.out, Path(ns.out), ("metrics.json",) + (("final.png",) if ns.video else ()))
    if ns.video is not None:
        _check_output_folder("--video", ns.video, ns.video.parent, (ns.video.name,))
    world = _build_world(ns)
    try:
        comm = dataclass_from_args(ns, CommConfig, "comm", success_prob=ns.comm_success, full=ns.full_comm)
        config = dataclass_from_args(ns, ExploreConfig, "explore", time_limit_s=ns.time_limit, comm=comm,
                                     sim=_sim_config(ns), occupancy=dataclass_from_args(ns, OccupancyConfig,
                                                                                        "occupancy"),
                                     backend=ns.backend, event=dataclass_from_args(
                                         ns, EventConfig, "event", **({"motion_model": str(ns.event_motion_model)}
                                                                      if ns.event_motion_model else {})),
                                     kinematic=dataclass_from_args(ns, KinematicConfig, "kinematic"))
    except ValueError as exc:
        raise MjexploreError(str(exc)) from None
    out = Path(ns.out)
    exp = Exploration(world, selector, config, seed=ns.seed)
    recorder = None
    if ns.video is not None:
        from mjexplore.viz.recorder import ExplorationRecorder

        recorder = ExplorationRecorder(exp, ns.video, frame_period_s=ns.frame_period, size_px=ns.frame_size,
                                       view=ns.view, scene=SceneStyle(shadows=ns.shadows))
        exp.tick_hooks.append(recorder)
    bar = _progress(exp, exp.time_limit_s)
    try:
        metrics = explore(exp)
    except BaseException:
        if recorder is not None:
            recorder.discard()
        raise
    finally:
        if bar is not None:
            bar.close()
    if recorder is not None:
        metrics["video"] = str(ns.video)
        metrics["picture"] = str(out / "final.png")
    metrics["world"] = world.summary()
    metrics["occupancy"]["cell_size_flag_m"] = ns.cell_size  # None: the map file's own
    metrics["occupancy"]["map_file_resolution_m"] = ros_yaml_resolution_m(ns.map)
    metrics["config"]["world"] = dataclasses.asdict(world.config)
    metrics["config"]["robot"] = dataclasses.asdict(world.robot_params)
    metrics["config"]["lidar"] = dataclasses.asdict(world.lidar)
    atomic_write_json(out / "metrics.json", metrics)  # before the video is finished: a failure there loses no result
    if recorder is not None:
        try:
            recorder.close(png_path=out / "final.png")
        except BaseException:
            recorder.discard()
            raise
    keys = ("completed", "termination_reason", "coverage", "sim_time_s", "decisions", "collisions",
            "real_time_factor")
    print(json.dumps({k: metrics[k] for k in keys} | {"metrics": str(out / "metrics.json")}))
    return 0


def _progress(exp, total_s: float):
    """A tqdm bar over simulated time on a terminal (tqdm stays silent when stderr is not one)."""
    from tqdm import tqdm

    bar = tqdm(total=round(total_s), unit="sim s", desc=f"exploring {exp.world.grid.name}", disable=None,
               mininterval=0.5, leave=False)
    state = {"shown": 0}

    def hook(e) -> None:
        now = int(e.sim.time_s)
        if now > state["shown"]:
            bar.update(now - state["shown"])
            state["shown"] = now
            bar.set_postfix(coverage=f"{100 * (e.curve_cov[-1] if e.curve_cov else 0):.1f}%", refresh=False)

    exp.tick_hooks.append(hook)
    return bar


def _require_torch() -> None:
    """Training needs PyTorch and TensorBoard, the ``[learn]`` extra; say so in one line when they are missing."""
    import importlib.util

    missing = [m for m in ("torch", "tensorboard") if importlib.util.find_spec(m) is None]
    if missing:
        raise MjexploreError(f"training needs {' and '.join(missing)}, which is not installed: "
                             "pip install 'mjexplore[learn]'")


def cmd_train_sac(ns: argparse.Namespace) -> int:
    _require_torch()
    from mjexplore.learning.config import load_config
    from mjexplore.learning.train_sac import train
    import dataclasses

    config = load_config(ns.config)
    if ns.backend is not None or ns.address is not None:
        if ns.address is not None and ns.backend != "ray":
            raise MjexploreError("--address needs --backend ray")
        config = dataclasses.replace(config, rollout_backend=ns.backend or config.rollout_backend,
                                     ray_address=ns.address or config.ray_address)
    result = train(config, ns.out, resume=ns.resume)
    print(json.dumps({"out": str(result.out_dir), "checkpoint": str(result.checkpoint), "env_steps": result.env_steps,
                      "updates": result.updates, "episodes": result.episodes, "wall_time_s": result.wall_time_s}))
    return 0


def _train_team_run(ns: argparse.Namespace, read_config, run) -> int:
    """A training verb whose run takes (config, out, resume=) and returns a result dataclass: ``--robots`` applied,
    the result printed as one JSON object (``out`` and ``best`` for its folder and best checkpoint)."""
    import dataclasses

    config = read_config(ns.config)
    if ns.robots is not None:
        config = dataclasses.replace(config, robots=ns.robots)
    result = dataclasses.asdict(run(config, ns.out, resume=ns.resume))
    names = {"out_dir": "out", "best_checkpoint": "best"}
    print(json.dumps({names.get(k, k): str(v) if isinstance(v, Path) else v for k, v in result.items()}))
    return 0


def cmd_train_dmedrl(ns: argparse.Namespace) -> int:
    _require_torch()
    from mjexplore.learning.maddpg import read_config, train

    return _train_team_run(ns, read_config, train)


def cmd_train_dagger(ns: argparse.Namespace) -> int:
    _require_torch()
    import dataclasses

    from mjexplore.learning.dagger import dagger, read_config

    def read(path):
        config = read_config(path)
        return config if ns.workers is None else dataclasses.replace(config, workers=ns.workers)

    return _train_team_run(ns, read, dagger)


def cmd_distill(ns: argparse.Namespace) -> int:
    _require_torch()
    from mjexplore.learning.distill import main as distill_main

    argv = ["--teacher", str(ns.teacher), "--records", str(ns.records), "--variant", str(ns.variant), "--out",
            str(ns.out)] + (["--config", str(ns.config)] if ns.config else []) + (["--resume"] if ns.resume else [])
    return distill_main(argv)


class _Parser(argparse.ArgumentParser):
    """Refuses bad flags in one line, like every other bad input (argparse prints its usage block first)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} -h)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mjexplore", description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--version", action="version", version=f"mjexplore {mjexplore.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("world", help="build a world from a map and print a JSON summary")
    _add_world_args(p)
    p.add_argument("--save-xml", type=Path, default=None, metavar="F", help="write the compiled model's MJCF to F")
    p.add_argument("--save-mesh", type=Path, default=None, metavar="F",
                   help="write the floor and walls (no robots) as a mesh: .glb (Y-up, as glTF), .obj, .stl, .ply (z-up)")
    p.set_defaults(func=cmd_world)

    p = sub.add_parser("demo", help="let robots wander a few seconds and write a rendered picture")
    _add_world_args(p)
    _add_noise_args(p)
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds")
    p.add_argument("--out", default="out/demo", help="output folder (world.png, summary.json)")
    p.add_argument("--size", type=int, default=768, help="picture side in pixels")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("goto", help="one robot maps and drives to a goal in the physics world (prints JSON)")
    p.add_argument("map", metavar="MAP", help="map file, bundled map name, or maze:SEED / rooms:SEED / hall:SEED")
    p.add_argument("--start", required=True, metavar="X,Y[,YAW]", help="start pose in world metres")
    p.add_argument("--goal", required=True, metavar="X,Y", help="goal position in world metres")
    p.add_argument("--seed", type=int, default=0, help="seed for sensor noise")
    p.add_argument("--time-limit", type=float, default=300.0, metavar="S", help="simulated seconds before giving up")
    p.add_argument("--cell-size", type=float, default=None, metavar="M",
                   help="metres per map cell (default: 1.0; a ROS YAML's resolution; 0.25 for a mesh)")
    add_dataclass_args(p, WorldConfig, "world")
    add_dataclass_args(p, RobotParams, "robot")
    add_dataclass_args(p, LidarConfig, "lidar")
    _add_noise_args(p)
    p.set_defaults(func=cmd_goto)

    p = sub.add_parser("explore", help="a team explores a map; writes DIR/metrics.json (and a video with --video)")
    _add_world_args(p)
    _add_noise_args(p)
    from mjexplore.mission.comm import CommConfig
    from mjexplore.mission.runner import ExploreConfig
    from mjexplore.mapping import OccupancyConfig
    from mjexplore.policies.registry import planner_names

    p.add_argument("--planner", default="nearest", help=f"goal selector: {', '.join(planner_names())}")
    p.add_argument("--checkpoint", type=Path, default=None, metavar="PATH",
                   help="trained network for --planner mrsac/student (default: the shipped one for the team size)")
    p.add_argument("--comm-success", type=float, default=0.8, metavar="P", help="link attempt success rate")
    p.add_argument("--full-comm", action="store_true", help="every pair always linked (centralized case)")
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="simulated seconds at most (default: auto, from the map's free area and the team size)")
    p.add_argument("--out", required=True, help="output folder (metrics.json, final.png)")
    p.add_argument("--video", type=Path, default=None, metavar="FILE.mp4", help="write an H.264 video here")
    p.add_argument("--frame-period", type=float, default=0.5, metavar="S", help="simulated seconds per video frame")
    p.add_argument("--frame-size", type=int, default=512, metavar="PX", help="side of each video half")
    p.add_argument("--view", choices=VIEWS, default="track",
                   help="the video's 3D camera: track (follows the team), orbit (circles it), top (the whole map)")
    p.add_argument("--shadows", action=argparse.BooleanOptionalAction, default=True,
                   help="shadows in the 3D view (--no-shadows: frames about 1.7x cheaper on a CPU renderer)")
    add_dataclass_args(p, CommConfig, "comm", exclude=("success_prob", "full"))
    p.add_argument("--backend", "--explore-backend", dest="backend", choices=BACKENDS, default="physics",
                   help="physics (MuJoCo dynamics, the reference for every reported figure), kinematic or event "
                        "(speed levers for training; see the README)")
    add_dataclass_args(p, ExploreConfig, "explore", exclude=("time_limit_s", "backend"))
    add_dataclass_args(p, OccupancyConfig, "occupancy")
    add_dataclass_args(p, EventConfig, "event")
    p.add_argument("--event-motion-model", type=Path, default=None, metavar="FILE.json",
                   help="the event backend's motion model, written by mjexplore fit-motion (default: the shipped fit)")
    add_dataclass_args(p, KinematicConfig, "kinematic")
    p.set_defaults(func=cmd_explore)

    from mjexplore.experiments import sweep

    p = sub.add_parser("benchmark", help="sweep maps x planners x team sizes x comm rates x seeds in parallel")
    sweep.add_arguments(p)
    p.set_defaults(func=sweep.cmd_benchmark)

    from mjexplore.app import motion_fit

    p = sub.add_parser("fit-motion", help="fit the event backend's motion model to physics runs (prints JSON)")
    motion_fit.add_arguments(p)
    p.set_defaults(func=motion_fit.cmd_fit_motion)

    train = sub.add_parser("train", help="train learned planners")
    tsub = train.add_subparsers(dest="algorithm", required=True, metavar="ALGO")
    p = tsub.add_parser("sac", help="MR-SAC: the team as one agent (mjexplore/learning/configs/*.yaml)")
    p.add_argument("--config", required=True, metavar="F", help="YAML config (e.g. mjexplore/learning/configs/smoke.yaml)")
    p.add_argument("--out", required=True, metavar="DIR", help="run folder: checkpoint, replay, logs")
    p.add_argument("--resume", action="store_true", help="continue the run in DIR from its last checkpoint")
    p.add_argument("--backend", choices=("local", "ray"), default=None,
                   help="rollout workers as local processes or Ray actors (default: the config's rollout_backend)")
    p.add_argument("--address", default=None, metavar="ADDR", help="Ray cluster address (with --backend ray)")
    p.set_defaults(func=cmd_train_sac)
    p = tsub.add_parser("dagger", help="students (or the teacher: network: teacher) that imitate an expert planner "
                                       "on their own states (DAgger)")
    p.add_argument("--config", required=True, metavar="F", help="YAML config (e.g. mjexplore/learning/configs/dagger_smoke.yaml)")
    p.add_argument("--out", required=True, metavar="DIR", help="run folder: data, checkpoints, log")
    p.add_argument("--resume", action="store_true", help="continue the run in DIR after its last checkpoint")
    p.add_argument("--robots", type=int, default=None, metavar="N", help="team size (default: the config's)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="processes that run each iteration's missions side by side (default: the config's; the "
                        "results do not depend on it, and a resumed run may change it)")
    p.set_defaults(func=cmd_train_dagger)
    p = tsub.add_parser("dmedrl", help="DME-DRL's sector actors by MADDPG (the paper's learned baseline)")
    p.add_argument("--config", required=True, metavar="F", help="YAML config (e.g. mjexplore/learning/configs/dmedrl_smoke.yaml)")
    p.add_argument("--out", required=True, metavar="DIR", help="run folder: checkpoints, replay, log")
    p.add_argument("--resume", action="store_true", help="continue the run in DIR after its last checkpoint")
    p.add_argument("--robots", type=int, default=None, metavar="N", help="team size (default: the config's)")
    p.set_defaults(func=cmd_train_dmedrl)

    p = sub.add_parser("distill", help="distil an MR-SAC teacher into per-robot students (paper 3.4, Table 1)")
    p.add_argument("--teacher", required=True, type=Path, metavar="CKPT", help="MR-SAC checkpoint")
    p.add_argument("--records", required=True, type=Path, metavar="DIR", help="MR-SAC run folder (replay.npz)")
    p.add_argument("--variant", type=int, choices=range(1, 13), default=6, metavar="1..12",
                   help="Table 1 student variant (default 6)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="run folder")
    p.add_argument("--config", type=Path, default=None, metavar="F", help="YAML (e.g. mjexplore/learning/configs/distill_smoke.yaml)")
    p.add_argument("--resume", action="store_true", help="continue the run in DIR")
    p.set_defaults(func=cmd_distill)

    bench = sub.add_parser("bench", help="benchmarks (print JSON)")
    bsub = bench.add_subparsers(dest="bench", required=True, metavar="WHAT")
    p = bsub.add_parser("sim", help="physics + LiDAR throughput: steps/s and real-time factor, LiDAR on and off")
    _add_world_args(p)
    p.add_argument("--seconds", type=float, default=20.0, help="simulated seconds")
    p.add_argument("--repeats", type=int, default=3, help="runs timed; the fastest counts")
    p.set_defaults(func=cmd_bench_sim)
    from mjexplore.app import bench_env

    p = bsub.add_parser("env", help="team environment decisions/s and completion times per backend, side by side")
    bench_env.add_arguments(p)
    p.set_defaults(func=bench_env.cmd_bench_env)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    try:
        if getattr(ns, "seed", None) is not None:  # world, demo, goto, explore, bench sim
            integer(ns.seed, "--seed", minimum=0)  # numpy's generators take no negative seed
        return ns.func(ns)
    except (MjexploreError, OSError) as exc:
        print(f"mjexplore: error: {error_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mjexplore: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
