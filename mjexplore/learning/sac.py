"""MR-SAC (paper 3.3.2): SAC for a team as one agent, one policy head, entropy and temperature per robot.

    J_Q  = E[ 1/2 (Q(s,a) - (r + γ (1 - d) V̄(s')))^2 ],   V̄(s) = Q̄(s, π(s)) + Σ_i α_i H_i(s)
    J_π  = E[ Σ_i α_i E_{a_i~π_i}[log π_i(a_i|s)] - Q(s, π(s)) ]
    J(α_i) = E[ α_i (H_i(s) - H_d,i(s)) ]

Expectations over actions are exact (the critic takes action distributions: one-hot for replayed
actions, the actor's probabilities otherwise), with twin critics (minimum) and soft target updates.
H_d,i is a fixed fraction of the maximum entropy log(#allowed actions) of robot i at each sample.

The networks and batches live on ``SacConfig.device`` (CUDA when asked for or, with "auto", present); state
dicts are always handed out on the CPU, so checkpoints load anywhere with ``weights_only=True``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from mjexplore.errors import MjexploreError
from mjexplore.policies.networks import Actor, ActorConfig, Critic, CriticConfig, conv_layout, set_channels_last
from mjexplore.learning.config import SacConfig
from mjexplore.learning.replay import Batch


@dataclass(frozen=True)
class UpdateStats:
    critic_loss: float
    actor_loss: float
    alpha: tuple[float, ...]
    entropy: tuple[float, ...]
    target_entropy: tuple[float, ...]
    q_mean: float


def build_networks(config: SacConfig) -> tuple[ActorConfig, CriticConfig]:
    actor = ActorConfig(n_robots=config.robots, encoder_channels=tuple(config.encoder_channels),
                        feature_dim=config.feature_dim, lstm_hidden=config.lstm_hidden,
                        head_tconv_channels=tuple(config.head_tconv_channels),
                        head_conv_channels=tuple(config.head_conv_channels),
                        distance_features=config.distance_features, norm=config.norm)
    critic = CriticConfig(n_robots=config.robots, encoder_channels=tuple(config.encoder_channels),
                          feature_dim=config.feature_dim, lstm_hidden=config.lstm_hidden, norm=config.norm,
                          head=config.critic_head, head_tconv_channels=tuple(config.head_tconv_channels),
                          head_conv_channels=tuple(config.head_conv_channels), shared_head=config.critic_shared_head)
    return actor, critic


def resolve_device(name: str) -> torch.device:
    """``SacConfig.device`` as a torch device: "auto" is CUDA when torch sees a GPU, else the CPU.

    Raises:
        MjexploreError: "cuda" asked for where torch sees no GPU.
    """
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise MjexploreError("key 'device' is 'cuda' but torch sees no CUDA GPU here; use device: auto or cpu")
    return torch.device(name)


def cpu_state(state):
    """A (nested) state dict with every tensor copied to the CPU: what checkpoints and rollout workers get."""
    if isinstance(state, torch.Tensor):
        return state.detach().to("cpu", copy=True)
    if isinstance(state, dict):
        return {k: cpu_state(v) for k, v in state.items()}
    if isinstance(state, (list, tuple)):
        return type(state)(cpu_state(v) for v in state)
    return state


class MrSac:
    """Networks, optimisers and the update rule."""

    def __init__(self, config: SacConfig, actor_config: ActorConfig, critic_config: CriticConfig):
        self.config = config
        self.device = resolve_device(config.device)
        # Built on the CPU (the same initial weights for a seed on any device), then moved.
        self.actor = set_channels_last(Actor(actor_config), config.channels_last).to(self.device)
        critics = [set_channels_last(Critic(critic_config), config.channels_last) for _ in range(2)]
        self.critics = torch.nn.ModuleList(critics).to(self.device)
        self.targets = copy.deepcopy(self.critics)
        for p in self.targets.parameters():
            p.requires_grad_(False)
        self.targets.eval()
        n = config.robots
        self.log_alpha = torch.full((n,), float(np.log(config.init_alpha)), device=self.device, requires_grad=True)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr_actor)
        self.critic_opt = torch.optim.Adam(self.critics.parameters(), lr=config.lr_critic)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=config.lr_alpha)
        self.share_actor_pass = True
        """Without batch norm, one actor pass serves the targets and the actor loss (`update`); False runs the two
        passes of batch norm's case instead (the same values up to float rounding, the reference of a test)."""

    @property
    def actor_pass_shared(self) -> bool:
        """Whether `update` runs the actor once (`share_actor_pass`, and no batch norm in it)."""
        return self.share_actor_pass and self.actor.config.norm != "batch"

    @property
    def alpha(self) -> torch.Tensor:
        return self.log_alpha.exp()

    def to_device(self, batch: Batch) -> Batch:
        """``batch`` (the replay's CPU tensors) on the learner's device."""
        return Batch(*(x.to(self.device, non_blocking=True) if x is not None else None for x in batch))

    @staticmethod
    def _actor_hidden(batch: Batch) -> tuple[torch.Tensor, torch.Tensor] | None:
        """The actor's stored LSTM state at the sequences' starts as ``(h, c)``, each (L, B, H); None: zeros."""
        if batch.actor_hidden is None:
            return None
        h = batch.actor_hidden.transpose(0, 2)  # (B, 2, L, H) -> (L, 2, B, H)
        return h[:, 0].contiguous(), h[:, 1].contiguous()

    def _layout(self, obs: torch.Tensor) -> torch.Tensor:
        """Observations laid out once for all the conv passes that read them (no re-layout in each network)."""
        return conv_layout(obs, self.actor.encoder.memory_format)

    def bc_loss(self, batch: Batch) -> torch.Tensor:
        """Mean negative log-likelihood of the batch's actions under the actor (imitation of demonstrations)."""
        batch = self.to_device(batch)
        t = batch.action.shape[1]
        _, logp, _, _ = self.actor(self._layout(batch.obs[:, :t]), batch.scale[:, :t], batch.mask[:, :t],
                                   self._actor_hidden(batch))
        taken = logp.gather(-1, batch.action[..., None])[..., 0]  # (B, T, n)
        # A robot the environment sent elsewhere (its frontier taken, nothing else allowed) executed an action
        # off its mask: nothing to imitate there.
        use = batch.mask[:, :t].gather(-1, batch.action[..., None])[..., 0].float() * batch.valid[..., None]
        return -(taken * use).sum() / use.sum().clamp(min=1.0)

    def bc_update(self, batch: Batch) -> float:
        """One behaviour-cloning step of the actor alone (before MR-SAC starts)."""
        self.actor.train()
        loss = self.bc_loss(batch)
        self.actor_opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.actor.parameters(), self.config.grad_clip)
        self.actor_opt.step()
        return float(loss.detach())

    @torch.no_grad()
    def _td_targets(self, batch: Batch, obs: torch.Tensor, p_all: torch.Tensor, logp_all: torch.Tensor
                    ) -> torch.Tensor:
        """(B, T) soft Bellman targets from the policy's (B, T+1, n, A) distributions on the batch's steps."""
        cfg = self.config
        entropy_all = -(p_all * logp_all).sum(-1)  # (B, T+1, n)
        q_next = torch.min(*(q(obs, batch.scale, p_all)[0] for q in self.targets))  # (B, T+1)
        v_next = q_next[:, 1:] + (self.alpha.detach() * entropy_all[:, 1:]).sum(-1)
        return cfg.reward_scale * batch.reward + cfg.gamma * (1.0 - batch.done) * v_next

    def _q_taken(self, batch: Batch, obs_t: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor] | None]:
        """Each critic's (B, T) Q of the executed actions, and a "pixel" critic's Q maps (None otherwise): Q of the
        executed actions is then a gather, Q of the policy an exact sum."""
        t = batch.action.shape[1]
        if self.critics[0].config.head == "pixel":
            maps = [q.q_maps(obs_t, batch.scale[:, :t])[0] for q in self.critics]
            return [m.gather(-1, batch.action[..., None])[..., 0].sum(-1) for m in maps], maps
        one_hot = F.one_hot(batch.action, batch.mask.shape[-1]).float()
        return [q(obs_t, batch.scale[:, :t], one_hot)[0] for q in self.critics], None

    @torch.no_grad()
    def td_error(self, batch: Batch) -> float:
        """The critic loss of `update` on ``batch``, without a step (held-out policy evaluation): the same
        train-mode passes, and batch norm's running statistics put back as they were."""
        kept = [b.clone() for b in (*self.actor.buffers(), *self.critics.buffers())]
        batch = self.to_device(batch)
        obs, t = self._layout(batch.obs), batch.action.shape[1]
        self.actor.train()
        self.critics.train()
        _, logp_all, p_all, _ = self.actor(obs, batch.scale, batch.mask, self._actor_hidden(batch))
        y = self._td_targets(batch, obs, p_all, logp_all)
        qs, _ = self._q_taken(batch, self._layout(batch.obs[:, :t]))
        for buffer, value in zip((*self.actor.buffers(), *self.critics.buffers()), kept):
            buffer.copy_(value)
        return float(self._critic_loss(qs, y, batch.valid))

    @staticmethod
    def _critic_loss(qs: list[torch.Tensor], y: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """Sum over the twin critics of half the mean squared residual on the valid steps."""
        denom = valid.sum().clamp(min=1.0)
        return sum(0.5 * (((qv - y) ** 2) * valid).sum() / denom for qv in qs)

    def update(self, batch: Batch, demo: Batch | None = None) -> UpdateStats:
        """One MR-SAC update; with ``demo`` (and ``bc_weight`` > 0) the actor also keeps imitating it."""
        cfg = self.config
        batch = self.to_device(batch)
        obs, scale, mask = self._layout(batch.obs), batch.scale, batch.mask
        t = batch.action.shape[1]
        obs_t = self._layout(batch.obs[:, :t])
        valid = batch.valid
        denom = valid.sum().clamp(min=1.0)
        alpha = self.alpha.detach()

        # ---- critic: soft Bellman residual on the replayed one-hot actions
        self.actor.train()
        # Without batch norm a step's policy does not depend on the other images of the batch, so one pass over the
        # T + 1 steps (with gradients) serves the targets (detached) and the actor loss (its first T steps).
        shared = self.actor_pass_shared
        with torch.set_grad_enabled(shared):
            _, logp_seq, p_seq, _ = self.actor(obs, scale, mask, self._actor_hidden(batch))
        y = self._td_targets(batch, obs, p_seq.detach(), logp_seq.detach())
        self.critics.train()
        qs, maps = self._q_taken(batch, obs_t)
        critic_loss = self._critic_loss(qs, y, valid)
        self.critic_opt.zero_grad()
        critic_loss.backward()
        torch.nn.utils.clip_grad_norm_(self.critics.parameters(), cfg.grad_clip)
        self.critic_opt.step()

        # ---- actor: E[sum_i alpha_i log p_i - Q(s, p)] with exact expectations over each robot's actions
        if shared:
            logp, p = logp_seq[:, :t], p_seq[:, :t]
        else:
            _, logp, p, _ = self.actor(obs_t, scale[:, :t], mask[:, :t], self._actor_hidden(batch))
        entropy = -(p * logp).sum(-1)  # (B, T, n)
        if maps is not None:  # the maps of this update's critics, before their step: no second critic pass
            q_pi = torch.min(*((m.detach() * p).sum((-1, -2)) for m in maps))
        else:
            for param in self.critics.parameters():
                param.requires_grad_(False)
            q_pi = torch.min(*(q(obs_t, scale[:, :t], p)[0] for q in self.critics))
            for param in self.critics.parameters():
                param.requires_grad_(True)
        actor_loss = (((-(alpha * entropy).sum(-1)) - q_pi) * valid).sum() / denom
        if demo is not None and cfg.bc_weight > 0:
            actor_loss = actor_loss + cfg.bc_weight * self.bc_loss(demo)
        self.actor_opt.zero_grad()
        actor_loss.backward()
        torch.nn.utils.clip_grad_norm_(self.actor.parameters(), cfg.grad_clip)
        self.actor_opt.step()

        # ---- temperatures, one per robot, towards H_d = ratio * log(#allowed)
        allowed = mask[:, :t].sum(-1).clamp(min=1).float()  # (B, T, n)
        target = cfg.target_entropy_ratio * allowed.log()
        ent = entropy.detach()
        alpha_loss = ((self.log_alpha.exp() * (ent - target)).sum(-1) * valid).sum() / denom
        self.alpha_opt.zero_grad()
        alpha_loss.backward()
        self.alpha_opt.step()

        # ---- soft target update (BatchNorm statistics are copied)
        with torch.no_grad():
            for tgt, src in zip(self.targets.parameters(), self.critics.parameters()):
                tgt.mul_(1.0 - cfg.tau).add_(src, alpha=cfg.tau)
            for tgt, src in zip(self.targets.buffers(), self.critics.buffers()):
                tgt.copy_(src)

        v = valid[..., None]
        w = v.sum().clamp(min=1.0)
        return UpdateStats(
            critic_loss=float(critic_loss.detach()), actor_loss=float(actor_loss.detach()),
            alpha=tuple(float(a) for a in self.alpha.detach()),
            entropy=tuple(float(e) for e in ((ent * v).sum((0, 1)) / w)),
            target_entropy=tuple(float(e) for e in ((target * v).sum((0, 1)) / w)),
            q_mean=float((qs[0].detach() * valid).sum() / denom),
        )

    # --------------------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        """Everything a checkpoint keeps, on the CPU whatever the learner's device."""
        return cpu_state({
            "actor": self.actor.state_dict(), "critics": self.critics.state_dict(),
            "targets": self.targets.state_dict(), "log_alpha": self.log_alpha.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict(),
        })

    def actor_state(self) -> dict:
        """The actor's weights on the CPU (for best.pt and the rollout workers)."""
        return cpu_state(self.actor.state_dict())

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critics.load_state_dict(state["critics"])
        self.targets.load_state_dict(state["targets"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.alpha_opt.load_state_dict(state["alpha_opt"])
