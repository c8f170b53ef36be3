"""Per-robot student policy of the distillation step (paper 3.4, Table 1).

Layout (paper 4): map feature extractor of C1 conv layers -> two fully connected layers -> one RNN (GRU or LSTM)
-> policy head of one fully connected layer, TC transposed conv layers and C2 conv layers -> one logit per pixel of
the robot's local observation, masked to its own frontier centres.

Sizes the paper leaves open are ours (``StudentConfig`` defaults, about 0.8 M parameters): conv widths 16, 32, 32, 32
(first C1 used), each conv followed by BN, ReLU and MaxPool2 with an adaptive max pool to 6 x 6, so the fully
connected sizes do not depend on C1; FC 1153 -> 256 -> 256; RNN with 128 units; head FC -> (16, 12, 12); transposed
convs (last TC of 32, 16, 8, 8: with TC = 4 the first keeps 12 x 12, then 12 -> 25 -> 50 -> 100); the observation
layers concatenated at full resolution; C2 - 1 conv3x3 of 8 channels and a 1x1 logit conv (C2 counts it). Larger
C1 / TC / C2 and LSTM over GRU only add layers, so Table 1's bigger variants have more parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn

from mjexplore.policies.networks import (
    Hidden,
    MapEncoder,
    SerializableConfig,
    UpsamplingHead,
    as_single_step,
    check_shape,
    masked_policy,
    robot_distances,
    sample_masked,
)

# Table 1 of the paper: index -> (C1, RNN, TC, C2).
_TABLE1: dict[int, tuple[int, Literal["gru", "lstm"], int, int]] = {
    1: (2, "gru", 3, 2),
    2: (2, "gru", 4, 3),
    3: (3, "gru", 3, 2),
    4: (3, "gru", 4, 3),
    5: (4, "gru", 3, 2),
    6: (4, "gru", 4, 3),
    7: (2, "lstm", 3, 2),
    8: (2, "lstm", 4, 3),
    9: (3, "lstm", 3, 2),
    10: (3, "lstm", 4, 3),
    11: (4, "lstm", 3, 2),
    12: (4, "lstm", 4, 3),
}


@dataclass(frozen=True)
class StudentConfig(SerializableConfig):
    """One robot's distilled policy; the defaults are Table 1's variant 6 (the paper's choice)."""

    n_obs_channels: int = 7
    """Layers of the local observation: 4 + n (unknown, free, obstacle, frontier centres, robot positions)."""
    c1: int = 4
    """Conv layers in the map feature extractor (Table 1: 2, 3 or 4)."""
    rnn: Literal["gru", "lstm"] = "gru"
    tc: int = 4
    """Transposed conv layers in the policy head (Table 1: 3 or 4)."""
    c2: int = 3
    """Conv layers after them, the 1x1 logit conv included (Table 1: 2 or 3)."""
    map_size: int = 100
    kernel_size: int = 3
    conv_channels: tuple[int, ...] = (16, 32, 32, 32)
    """Extractor conv widths; the first ``c1`` are used."""
    feature_grid: int = 6
    """Side of the extractor's last map after adaptive max pooling."""
    fc_dim: int = 256
    """Width of the two fully connected layers."""
    rnn_hidden: int = 128
    rnn_layers: int = 1
    head_grid: int = 12
    """Side of the grid the head's fully connected layer fills; on the map's halving chain (100, 50, 25, 12, ...)."""
    head_channels: int = 16
    """Channels of that grid."""
    tconv_channels: tuple[int, ...] = (32, 16, 8, 8)
    """Transposed conv widths; the last ``tc`` are used."""
    conv_width: int = 8
    """Width of the c2 - 1 hidden 3x3 convs."""
    obs_skip: bool = True
    """Concatenate the observation layers before the convs (as the actor's heads do), so a pixel's logit sees it."""
    distance_features: bool = False
    """With ``obs_skip``, also each pixel's distance to every robot layer's position (as the actor's
    ``distance_features``; the student learns which layer is its own robot)."""
    n_feature_layers: int = 0
    """Frontier feature layers after the observation layers (`mjexplore.decision.features`; 0: the paper's input)."""

    def __post_init__(self) -> None:
        if self.rnn not in ("gru", "lstm"):
            raise ValueError(f"StudentConfig.rnn must be 'gru' or 'lstm', got {self.rnn!r}")
        if not 1 <= self.c1 <= len(self.conv_channels):
            raise ValueError(f"StudentConfig.c1 must be in 1..{len(self.conv_channels)} (len(conv_channels)), "
                             f"got {self.c1}")
        if not 1 <= self.tc <= len(self.tconv_channels):
            raise ValueError(f"StudentConfig.tc must be in 1..{len(self.tconv_channels)} (len(tconv_channels)), "
                             f"got {self.tc}")
        for name in ("n_obs_channels", "c2", "map_size", "kernel_size", "feature_grid", "fc_dim", "rnn_hidden",
                     "rnn_layers", "head_grid", "head_channels", "conv_width"):
            if getattr(self, name) < 1:
                raise ValueError(f"StudentConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.n_feature_layers < 0:
            raise ValueError(f"StudentConfig.n_feature_layers must be >= 0, got {self.n_feature_layers}")

    @classmethod
    def table1(cls, index: int, **overrides: object) -> StudentConfig:
        """Variant ``index`` (1..12) of the paper's Table 1; ``overrides`` set other fields (e.g. n_obs_channels)."""
        if index not in _TABLE1:
            raise ValueError(f"Table 1 has variants 1..12, got {index}")
        c1, rnn, tc, c2 = _TABLE1[index]
        return cls(c1=c1, rnn=rnn, tc=tc, c2=c2, **overrides)  # type: ignore[arg-type]

    @property
    def n_actions(self) -> int:
        return self.map_size * self.map_size

    @property
    def in_channels(self) -> int:
        """Channels of the input tensor: observation layers, then feature layers."""
        return self.n_obs_channels + self.n_feature_layers


class Student(nn.Module):
    """A robot's decentralised policy over the pixels of its local observation.

    BatchNorm follows the module's train/eval mode; call ``eval()`` before acting in an environment.
    """

    def __init__(self, config: StudentConfig) -> None:
        super().__init__()
        self.config = config
        cfg = config
        self.encoder = MapEncoder(cfg.in_channels, cfg.conv_channels[: cfg.c1], cfg.fc_dim, cfg.map_size,
                                  cfg.kernel_size, out_grid=cfg.feature_grid)
        self.fc = nn.Linear(cfg.fc_dim, cfg.fc_dim)
        rnn_type = nn.GRU if cfg.rnn == "gru" else nn.LSTM
        self.rnn = rnn_type(cfg.fc_dim, cfg.rnn_hidden, cfg.rnn_layers, batch_first=True)
        self.head_fc = nn.Linear(cfg.rnn_hidden, cfg.head_channels * cfg.head_grid**2)
        self.head = UpsamplingHead(
            cfg.head_channels,
            cfg.head_grid,
            cfg.map_size,
            cfg.tconv_channels[len(cfg.tconv_channels) - cfg.tc :],
            (cfg.conv_width,) * (cfg.c2 - 1),
            skip_channels=(cfg.in_channels + (cfg.n_obs_channels - 4) * cfg.distance_features) if cfg.obs_skip else 0,
            kernel_size=cfg.kernel_size,
        )

    def initial_hidden(self, batch: int) -> Hidden:
        """Zero RNN state: ``h`` (GRU) or ``(h, c)`` (LSTM), each (rnn_layers, batch, rnn_hidden)."""
        ref = self.rnn.weight_hh_l0
        shape = (self.config.rnn_layers, batch, self.config.rnn_hidden)
        return ref.new_zeros(shape) if self.config.rnn == "gru" else (ref.new_zeros(shape), ref.new_zeros(shape))

    def forward(
        self, obs: torch.Tensor, scale: torch.Tensor, mask: torch.Tensor, hidden: Hidden | None = None
    ) -> tuple[torch.Tensor, Hidden]:
        """Run a batch of decision sequences.

        Args:
            obs: (B, T, in_channels, S, S) float local observation layers (then the feature layers).
            scale: (B, T, 1) float metres per pixel.
            mask: (B, T, S * S) bool, True at the robot's allowed pixels.
            hidden: RNN state from the previous step, or None for zeros.

        Returns:
            ``(log_probs, new_hidden)``; log_probs (B, T, S * S) float32, finite, exp() exactly 0 off-mask.
        """
        cfg = self.config
        check_shape("Student obs", obs, (None, None, cfg.in_channels, cfg.map_size, cfg.map_size))
        b, t = obs.shape[:2]
        check_shape("Student scale", scale, (b, t, 1))
        check_shape("Student mask", mask, (b, t, cfg.n_actions))
        flat_obs = obs.flatten(0, 1)
        _, feature = self.encoder(flat_obs, scale.flatten(0, 1))
        feature = torch.relu(self.fc(feature))
        seq, new_hidden = self.rnn(feature.view(b, t, -1), hidden)
        grid = torch.relu(self.head_fc(seq.reshape(b * t, -1))).view(-1, cfg.head_channels, cfg.head_grid,
                                                                      cfg.head_grid)
        skip = None
        if cfg.obs_skip:
            robots = flat_obs[:, 4 : cfg.n_obs_channels]
            skip = torch.cat([flat_obs, robot_distances(robots)], 1) if cfg.distance_features else flat_obs
        logits = self.head(grid, skip=skip).view(b, t, cfg.n_actions)
        _, log_probs, _ = masked_policy(logits, mask)
        return log_probs, new_hidden

    @torch.no_grad()
    def act(
        self,
        obs: torch.Tensor,
        scale: torch.Tensor,
        mask: torch.Tensor,
        hidden: Hidden | None = None,
        deterministic: bool = True,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, Hidden]:
        """One decision step.

        Args:
            obs: (B, in_channels, S, S) float (a (B, 1, ...) step axis is also accepted, likewise for the others).
            scale: (B, 1) float metres per pixel.
            mask: (B, S * S) bool, or the env's int8 ``infos[agent]["action_mask"]``; an allowed pixel per row.
            hidden: RNN state from the previous step, or None at the start of an episode.
            deterministic: argmax (the default: the student imitates the teacher's most probable action).
            generator: randomness for sampling.

        Returns:
            ``(actions, new_hidden)``: actions (B,) int64 flat pixel indices inside the mask.
        """
        obs, scale, mask = as_single_step(obs, scale, mask)
        device = self.rnn.weight_hh_l0.device  # a student training on CUDA acting on CPU tensors
        log_probs, new_hidden = self(obs.to(device), scale.to(device), mask.to(device), hidden)
        return sample_masked(log_probs[:, 0].to(obs.device), mask[:, 0], deterministic, generator), new_hidden
