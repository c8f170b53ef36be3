"""MR-SAC teacher networks (paper Figures 3 and 4): a recurrent actor with one policy head per robot, and a critic.

Both read the team observation: a (4 + n, S, S) binary tensor (unknown, free, obstacle, frontier centres, one layer
per robot position; S = 100) and the map scale in metres per pixel, fed as ``log(scale)``. An action is a pixel of the
S x S map (S * S = 10 000 choices per robot); a mask restricts each robot to the frontier centres.

The paper gives the layer types and order but few sizes; the sizes chosen here (CPU-friendly, about 1.8 M parameters
for three robots) are the ``ActorConfig`` / ``CriticConfig`` defaults:

* map feature extractor: three blocks conv3x3 (16, 32, 32 channels) -> BN -> ReLU -> MaxPool2 (100 -> 50 -> 25 -> 12),
  flatten, concatenate ``log(scale)``, Linear -> 256, ReLU; then a one-layer LSTM with 256 hidden units.
* policy head (one per robot): the LSTM vector -> Linear -> 16 channels tiled over the 12 x 12 grid, concatenated with
  the extractor's (32, 12, 12) map; transposed convs 4x4 / stride 2 (32, 16, 8 channels: 12 -> 25 -> 50 -> 100, the
  paper's zero-Pad replaced by ``output_padding`` where the target size is odd); concatenated with the observation
  layers (full-resolution skip, so a logit can depend on its own pixel); conv3x3 -> 8, ReLU, conv1x1 -> one logit.
* critic: the same extractor over the observation plus n action layers, the LSTM, Linear -> Q.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, TypeVar

import torch
import torch.nn.functional as F
from torch import nn

Hidden = torch.Tensor | tuple[torch.Tensor, torch.Tensor]
"""Recurrent state: ``(h, c)`` for an LSTM, ``h`` for a GRU; each (num_layers, B, hidden) float."""

MASKED_LOGIT = -1e9
"""Logit given to masked-out actions: softmax gives exactly 0 there, and log-probs stay finite (0 * log p = 0)."""

_MIN_SCALE = 1e-6

_C = TypeVar("_C", bound="SerializableConfig")


class SerializableConfig:
    """Mixin for frozen dataclass configs stored in checkpoints as plain JSON values (tuples become lists)."""

    def to_dict(self) -> dict[str, Any]:
        """Field name -> int / float / str / bool / list value."""
        return {
            f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
            for f in dataclasses.fields(self)  # type: ignore[arg-type]
        }

    @classmethod
    def from_dict(cls: type[_C], values: dict[str, Any]) -> _C:
        """Inverse of ``to_dict``; missing keys take their defaults, unknown keys are an error."""
        fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(values) - set(fields))
        if unknown:
            raise ValueError(f"{cls.__name__}.from_dict: unknown keys {unknown}; expected a subset of {sorted(fields)}")
        kwargs = {k: tuple(v) if isinstance(fields[k].default, tuple) else v for k, v in values.items()}
        return cls(**kwargs)


NORMS = ("batch", "layer", "none")
"""Normalisation after each encoder conv: batch norm (the paper's networks), layer norm (over channels and pixels:
the same in training and acting, so an off-policy critic's online and target values agree), or none."""


def check_norm(owner: str, norm: str) -> None:
    if norm not in NORMS:
        raise ValueError(f"{owner}.norm must be one of {NORMS}, got {norm!r}")


def halving_sizes(map_size: int, n_halvings: int) -> list[int]:
    """Spatial sizes after 0..n_halvings MaxPool2d(2) layers: ``[100, 50, 25, 12, ...]`` for 100."""
    sizes = [map_size]
    for _ in range(n_halvings):
        sizes.append(sizes[-1] // 2)
    if sizes[-1] < 1:
        raise ValueError(f"a {map_size} px map cannot be halved {n_halvings} times; use fewer conv blocks")
    return sizes


def check_shape(name: str, tensor: torch.Tensor, expected: Sequence[int | None]) -> None:
    """Raise a ValueError naming ``name`` unless ``tensor`` has ``expected`` shape (None: any size)."""
    if tensor.dim() != len(expected) or any(e is not None and s != e for s, e in zip(tensor.shape, expected)):
        want = "(" + ", ".join("*" if e is None else str(e) for e in expected) + ")"
        raise ValueError(f"{name} must have shape {want}, got {tuple(tensor.shape)}")


def log_scale(scale: torch.Tensor) -> torch.Tensor:
    """(N, 1) metres per pixel -> (N, 1) log metres per pixel, the scalar feature the networks read."""
    return torch.log(scale.clamp_min(_MIN_SCALE))


def as_bool_mask(mask: torch.Tensor) -> torch.Tensor:
    """A bool mask, or a 0/1 integer one as the envs hand it out (int8, Gymnasium's dtype), as bool.

    ``~`` and ``masked_fill`` need bool: on an int8 mask ``~`` flips bits (1 -> -2) instead of negating.
    """
    return mask if mask.dtype == torch.bool else mask != 0


def masked_policy(logits: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The paper's filter + softmax over the last axis.

    Args:
        logits: (..., A) float raw logits.
        mask: (..., A) bool (or 0/1 integer), True where the action is allowed. A row with no allowed action (e.g.
            a padded step) comes out uniform rather than NaN.

    Returns:
        ``(masked_logits, log_probs, probs)``, each (..., A) float32; off-mask ``masked_logits`` are ``MASKED_LOGIT``,
        ``probs`` are exactly 0 and ``log_probs`` finite.
    """
    masked = logits.float().masked_fill(~as_bool_mask(mask), MASKED_LOGIT)
    log_probs = torch.log_softmax(masked, dim=-1)
    # softmax, not log_probs.exp(): exp of the -1e9 off-mask log-probs takes a slow path on CPU.
    return masked, log_probs, torch.softmax(masked, dim=-1)


def sample_masked(
    masked_logits: torch.Tensor, mask: torch.Tensor, deterministic: bool, generator: torch.Generator | None
) -> torch.Tensor:
    """Sample (or argmax) an allowed action per row with the Gumbel-max trick.

    Gumbel-max rather than ``torch.multinomial``, which is known to return zero-probability entries on rare draws;
    here a masked-out action can never win.

    Args:
        masked_logits: (..., A) float masked logits or log-probs, as returned by ``masked_policy``.
        mask: (..., A) bool (or 0/1 integer); every row must allow at least one action.
        deterministic: take the most probable action instead of sampling.
        generator: source of randomness for sampling (on the logits' device); None uses torch's default generator.

    Returns:
        (...,) int64 action indices, always inside the mask.
    """
    mask = as_bool_mask(mask)
    if not bool(mask.any(dim=-1).all()):
        raise ValueError(
            "every robot needs at least one allowed action in the mask; when there are fewer frontiers than robots,"
            " add the robot's own cell (paper 3.3.3)"
        )
    scores = masked_logits
    if not deterministic:
        tiny = torch.finfo(masked_logits.dtype).tiny
        u = torch.rand(masked_logits.shape, generator=generator, device=masked_logits.device, dtype=masked_logits.dtype)
        scores = masked_logits - torch.log(-torch.log(u.clamp_(min=tiny)))
    return scores.masked_fill(~mask, -math.inf).argmax(dim=-1)


CONV_MEMORY_FORMAT = torch.channels_last
"""Layout of the conv stacks' weights and inputs: oneDNN's convolutions, pooling and batch norm run on
channels-last (NHWC) tensors without reordering them (docs/learner.md has the measured gain). The same values up
to float rounding. A module's layout is its ``memory_format`` attribute; `set_channels_last` switches a network."""

Parts = torch.Tensor | Sequence[torch.Tensor]
"""One (N, C, H, W) tensor, or its channels given as several tensors (N, C_k, H, W) that are never concatenated."""


def set_channels_last(module: nn.Module, enabled: bool) -> nn.Module:
    """Switch every conv stack of ``module`` (weights and the inputs it lays out) to channels-last or to NCHW."""
    fmt = torch.channels_last if enabled else torch.contiguous_format
    for m in module.modules():
        if isinstance(m, (MapEncoder, UpsamplingHead)):
            m.memory_format = fmt
            m.to(memory_format=fmt)
    return module


def conv_layout(x: torch.Tensor, memory_format: torch.memory_format) -> torch.Tensor:
    """(B, T, C, H, W) -> the same values with each image laid out as a conv stack reads it (``memory_format``).

    Flattening B and T then costs no copy, and the conv stacks no re-layout: a batch laid out once serves every
    network pass of an update.
    """
    b, t = x.shape[:2]
    return x.flatten(0, 1).contiguous(memory_format=memory_format).view(b, t, *x.shape[2:])


def conv_of_parts(conv: nn.Conv2d, parts: Parts, memory_format: torch.memory_format) -> torch.Tensor:
    """``conv`` of the channel concatenation of ``parts``, without building it.

    A convolution is linear in its input channels: one conv per part on its slice of the weights, summed. That
    saves writing (and re-laying out) the concatenation, and in backward the gradient of the parts that need none
    (the observation layers); the same values up to float rounding.
    """
    if isinstance(parts, torch.Tensor):
        return conv(parts.contiguous(memory_format=memory_format))
    total = sum(part.shape[1] for part in parts)
    if total != conv.in_channels:
        raise ValueError(f"parts with {total} channels in all, the conv takes {conv.in_channels}")
    out, start = None, 0
    for part in parts:
        c = part.shape[1]
        y = F.conv2d(part.contiguous(memory_format=memory_format), conv.weight[:, start:start + c],
                     conv.bias if out is None else None, conv.stride, conv.padding, conv.dilation, conv.groups)
        out = y if out is None else out + y
        start += c
    return out


class MapEncoder(nn.Module):
    """Map feature extractor: conv blocks (conv, BN, ReLU, MaxPool2d(2)), then flatten + log scale -> Linear, ReLU.

    ``(N, C, S, S), (N, 1) -> spatial (N, channels[-1], g, g), feature (N, feature_dim)``; g = S halved once per
    block (12 for S = 100 and three blocks), or ``out_grid`` if given (an adaptive max pool brings the map to it, so
    the linear layer's size does not depend on the number of blocks).
    """

    def __init__(
        self,
        in_channels: int,
        channels: Sequence[int],
        feature_dim: int,
        map_size: int = 100,
        kernel_size: int = 3,
        out_grid: int | None = None,
        norm: str = "batch",
    ) -> None:
        super().__init__()
        if not channels:
            raise ValueError("MapEncoder needs at least one conv block")
        check_norm("MapEncoder", norm)
        layers: list[nn.Module] = []
        prev = in_channels
        for width in channels:
            layers.append(nn.Conv2d(prev, width, kernel_size, padding=kernel_size // 2, bias=norm == "none"))
            if norm != "none":
                layers.append(nn.BatchNorm2d(width) if norm == "batch" else nn.GroupNorm(1, width))
            layers += [nn.ReLU(inplace=True), nn.MaxPool2d(2)]
            prev = width
        grid = halving_sizes(map_size, len(channels))[-1]
        if out_grid is not None and out_grid != grid:
            if out_grid > grid:
                raise ValueError(
                    f"MapEncoder out_grid {out_grid} exceeds the {grid} px map left by {len(channels)} blocks"
                )
            layers.append(nn.AdaptiveMaxPool2d(out_grid))
            grid = out_grid
        self.convs = nn.Sequential(*layers)
        self.in_channels = in_channels
        self.map_size = map_size
        self.out_channels = prev
        self.grid = grid
        self.linear = nn.Linear(prev * grid * grid + 1, feature_dim)
        self.memory_format = CONV_MEMORY_FORMAT
        self.convs.to(memory_format=self.memory_format)

    def forward(self, x: Parts, scale: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (N, C, S, S) float, or its channels in parts (`conv_of_parts`); scale: (N, 1) metres per pixel."""
        parts = [x] if isinstance(x, torch.Tensor) else list(x)
        n = parts[0].shape[0]
        for part in parts:
            check_shape("MapEncoder input", part, (n, None, self.map_size, self.map_size))
        if sum(part.shape[1] for part in parts) != self.in_channels:
            shapes = " + ".join(str(tuple(part.shape)) for part in parts)
            raise ValueError(f"MapEncoder input must have {self.in_channels} channels, got {shapes}")
        check_shape("MapEncoder scale", scale, (n, 1))
        first = conv_of_parts(self.convs[0], x, self.memory_format)
        spatial = self.convs[1:](first)
        flat = torch.cat([spatial.flatten(1), log_scale(scale).to(spatial.dtype)], dim=1)
        return spatial, torch.relu(self.linear(flat))


class UpsamplingHead(nn.Module):
    """Feature grid -> one logit per map pixel: transposed convs up to S x S, optional skip concat, convs.

    ``(N, in_channels, g, g) [, skip (N, skip_channels, S, S)] -> (N, out_channels * S * S)`` (channel-major).
    The last transposed convs double the size (kernel 4, stride 2, ``output_padding`` 1 where the target is odd,
    e.g. 12 -> 25 -> 50 -> 100); any extra ones in front keep it (kernel 3, stride 1). Each is followed by ReLU,
    as is each of ``conv_channels`` (3x3 convs); a final 1x1 conv gives the logit (``out_channels`` of them: one
    map each).
    """

    def __init__(
        self,
        in_channels: int,
        in_grid: int,
        map_size: int,
        tconv_channels: Sequence[int],
        conv_channels: Sequence[int],
        skip_channels: int = 0,
        kernel_size: int = 3,
        out_channels: int = 1,
    ) -> None:
        super().__init__()
        sizes = [map_size]
        while sizes[-1] > in_grid:
            sizes.append(sizes[-1] // 2)
        if sizes[-1] != in_grid:
            raise ValueError(f"a {in_grid} px grid is not on the halving chain of a {map_size} px map {sizes}")
        targets = sizes[::-1][1:]  # e.g. [25, 50, 100] from 12
        n_keep = len(tconv_channels) - len(targets)
        if n_keep < 0:
            raise ValueError(f"{len(tconv_channels)} transposed convs cannot upsample {in_grid} -> {map_size}; "
                             f"give at least {len(targets)}")
        layers: list[nn.Module] = []
        prev, size = in_channels, in_grid
        for i, width in enumerate(tconv_channels):
            if i < n_keep:
                layers.append(nn.ConvTranspose2d(prev, width, 3, stride=1, padding=1))
            else:
                target = targets[i - n_keep]
                layers.append(nn.ConvTranspose2d(prev, width, 4, stride=2, padding=1, output_padding=target - 2 * size))
                size = target
            layers.append(nn.ReLU(inplace=True))
            prev = width
        self.tconvs = nn.Sequential(*layers)
        convs: list[nn.Module] = []
        prev += skip_channels
        for width in conv_channels:
            convs += [nn.Conv2d(prev, width, kernel_size, padding=kernel_size // 2), nn.ReLU(inplace=True)]
            prev = width
        convs.append(nn.Conv2d(prev, out_channels, 1))
        self.convs = nn.Sequential(*convs)
        self.skip_channels = skip_channels
        self.memory_format = CONV_MEMORY_FORMAT
        self.to(memory_format=self.memory_format)

    def forward(self, x: torch.Tensor, skip: Parts | None = None) -> torch.Tensor:
        """x (N, in_channels, g, g), skip (N, skip_channels, S, S) or its channels in parts -> (N, out * S * S)."""
        up = self.tconvs(x.contiguous(memory_format=self.memory_format))
        parts = [up]
        if self.skip_channels:
            if skip is None:
                raise ValueError(f"this head concatenates a {self.skip_channels}-channel skip input; pass skip")
            parts += [p.to(up.dtype) for p in ([skip] if isinstance(skip, torch.Tensor) else skip)]
        return self.convs[1:](conv_of_parts(self.convs[0], parts, self.memory_format)).flatten(1)


@dataclass(frozen=True)
class ActorConfig(SerializableConfig):
    """MR-SAC actor (Figure 3). Sizes the paper leaves open are ours; see the module docstring."""

    n_robots: int
    """Number of robots n: 4 + n observation layers and n policy heads."""
    map_size: int = 100
    """Side S of the square observation, in pixels."""
    encoder_channels: tuple[int, ...] = (16, 32, 32)
    """Output channels of the extractor's conv blocks; each block halves the map (100 -> 50 -> 25 -> 12)."""
    kernel_size: int = 3
    feature_dim: int = 256
    """Width of the extractor's linear layer (the LSTM input)."""
    lstm_hidden: int = 256
    lstm_layers: int = 1
    head_vector_channels: int = 16
    """Channels the LSTM vector is projected to before it is tiled over the extractor's grid in each head."""
    head_tconv_channels: tuple[int, ...] = (32, 16, 8)
    """Transposed conv widths of each head; the last len(encoder_channels) of them double the size."""
    head_conv_channels: tuple[int, ...] = (8,)
    """3x3 conv widths after the observation skip, before the 1x1 logit conv."""
    distance_features: bool = False
    """Give each head two more skip layers: every pixel's distance to its robot and to the nearest teammate
    (computed from the robot layers, so the observation stays the paper's). Convolutions see only a few
    pixels; "near me, far from the others" is then one weight away instead of a receptive field away."""
    norm: str = "batch"
    """The encoder's normalisation (`NORMS`)."""
    n_feature_layers: int = 0
    """Per robot: that robot's frontier feature layers (`mjexplore.decision.features`: its path costs, its
    teammates', information gain, separation, claims) join its head's skip, so that each head can read the
    utility a classic planner would give it (an actor trained by imitation, `mjexplore.learning.teacher_dagger`)."""

    def __post_init__(self) -> None:
        check_norm("ActorConfig", self.norm)
        positive = ("n_robots", "map_size", "kernel_size", "feature_dim", "lstm_hidden", "lstm_layers",
                    "head_vector_channels")
        for name in positive:
            if getattr(self, name) < 1:
                raise ValueError(f"ActorConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.n_feature_layers < 0:
            raise ValueError(f"ActorConfig.n_feature_layers must be >= 0, got {self.n_feature_layers}")
        if len(self.head_tconv_channels) < len(self.encoder_channels):
            raise ValueError("ActorConfig.head_tconv_channels needs at least one transposed conv per encoder block "
                             f"({len(self.encoder_channels)}), got {self.head_tconv_channels}")
        halving_sizes(self.map_size, len(self.encoder_channels))

    @property
    def obs_channels(self) -> int:
        return 4 + self.n_robots

    @property
    def n_actions(self) -> int:
        return self.map_size * self.map_size


def robot_distances(layers: torch.Tensor) -> torch.Tensor:
    """(N, n, S, S) robot position layers -> each pixel's distance to each robot's position (the centroid of its
    layer), in map sides (0 at the robot, about 1.41 at the far corner); 1 everywhere for an empty layer."""
    n_img, n, h, w = layers.shape
    ys = torch.arange(h, dtype=layers.dtype, device=layers.device)
    xs = torch.arange(w, dtype=layers.dtype, device=layers.device)
    mass = layers.sum((2, 3))  # (N, n)
    cy = (layers.sum(3) * ys).sum(2) / mass.clamp(min=1e-6)
    cx = (layers.sum(2) * xs).sum(2) / mass.clamp(min=1e-6)
    d = torch.sqrt((ys[None, None, :, None] - cy[..., None, None]) ** 2
                   + (xs[None, None, None, :] - cx[..., None, None]) ** 2) / max(h, w)
    return torch.where(mass[..., None, None] > 0, d, torch.ones_like(d))


class _TiledHead(nn.Module):
    """One robot's map head: tile the LSTM vector over the grid, concat with the map features, upsample to one
    value per pixel (a policy logit in the actor, a Q value in a "pixel" critic)."""

    def __init__(self, lstm_hidden: int, vector_channels: int, grid_channels: int, grid: int, map_size: int,
                 tconv_channels: Sequence[int], conv_channels: Sequence[int], skip_channels: int,
                 kernel_size: int, out_channels: int = 1) -> None:
        super().__init__()
        self.vector = nn.Linear(lstm_hidden, vector_channels)
        self.up = UpsamplingHead(grid_channels + vector_channels, grid, map_size, tconv_channels, conv_channels,
                                 skip_channels=skip_channels, kernel_size=kernel_size, out_channels=out_channels)

    def forward(self, spatial: torch.Tensor, vector: torch.Tensor, skip: Parts) -> torch.Tensor:
        """spatial (N, Ce, g, g), vector (N, H), skip (N, C, S, S) or its parts -> (N, out * S * S)."""
        v = torch.relu(self.vector(vector))[:, :, None, None].expand(-1, -1, *spatial.shape[2:])
        return self.up(torch.cat([spatial, v], dim=1), skip=skip)


def _actor_head(config: ActorConfig, grid_channels: int, grid: int) -> _TiledHead:
    return _TiledHead(config.lstm_hidden, config.head_vector_channels, grid_channels, grid, config.map_size,
                      config.head_tconv_channels, config.head_conv_channels,
                      config.obs_channels + (2 if config.distance_features else 0) + config.n_feature_layers,
                      config.kernel_size)


class _Trunk(NamedTuple):
    flat_obs: torch.Tensor
    spatial: torch.Tensor
    vector: torch.Tensor
    dist: torch.Tensor | None
    """(B * T, n, S, S) each pixel's distance to each robot (``distance_features``), else None."""


class Actor(nn.Module):
    """Centralised MR-SAC actor: one action distribution over the map's pixels per robot.

    BatchNorm follows the module's train/eval mode; call ``eval()`` before acting in an environment.
    """

    def __init__(self, config: ActorConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = MapEncoder(config.obs_channels, config.encoder_channels, config.feature_dim,
                                  config.map_size, config.kernel_size, norm=config.norm)
        self.lstm = nn.LSTM(config.feature_dim, config.lstm_hidden, config.lstm_layers, batch_first=True)
        self.heads = nn.ModuleList(
            _actor_head(config, self.encoder.out_channels, self.encoder.grid) for _ in range(config.n_robots)
        )

    def initial_hidden(self, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Zero LSTM state ``(h, c)``, each (lstm_layers, batch, lstm_hidden), on the module's device."""
        ref = self.lstm.weight_hh_l0
        shape = (self.config.lstm_layers, batch, self.config.lstm_hidden)
        return ref.new_zeros(shape), ref.new_zeros(shape)

    def forward(
        self,
        obs: torch.Tensor,
        scale: torch.Tensor,
        mask: torch.Tensor,
        hidden: tuple[torch.Tensor, torch.Tensor] | None = None,
        features: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """Run a batch of decision sequences.

        Args:
            obs: (B, T, 4 + n, S, S) float binary layers.
            scale: (B, T, 1) float metres per pixel.
            mask: (B, T, n, S * S) bool, True where robot i may choose the pixel.
            hidden: LSTM state from the previous step, or None for zeros.
            features: (B, T, n, F, S, S) float, robot i's feature layers for head i; required when the config
                has ``n_feature_layers`` F > 0, else None.

        Returns:
            ``(masked_logits, log_probs, probs, new_hidden)``; the first three (B, T, n, S * S) float32 as in
            ``masked_policy``, probs summing to 1 per robot.
        """
        cfg = self.config
        check_shape("Actor obs", obs, (None, None, cfg.obs_channels, cfg.map_size, cfg.map_size))
        b, t = obs.shape[:2]
        check_shape("Actor scale", scale, (b, t, 1))
        check_shape("Actor mask", mask, (b, t, cfg.n_robots, cfg.n_actions))
        if (features is None) != (cfg.n_feature_layers == 0):
            raise ValueError(f"this actor takes {cfg.n_feature_layers} feature layers per robot; "
                             f"features {'missing' if features is None else 'given'}")
        if features is not None:
            check_shape("Actor features", features, (b, t, cfg.n_robots, cfg.n_feature_layers, cfg.map_size,
                                                     cfg.map_size))
            features = features.flatten(0, 1)
        trunk, new_hidden = self.trunk(obs, scale, hidden)
        logits = torch.stack([self.head_logits(i, trunk, None if features is None else features[:, i])
                              for i in range(cfg.n_robots)], dim=1)
        masked, log_probs, probs = masked_policy(logits.view(b, t, cfg.n_robots, cfg.n_actions), mask)
        return masked, log_probs, probs, new_hidden

    def trunk(self, obs: torch.Tensor, scale: torch.Tensor, hidden=None) -> tuple[_Trunk, tuple]:
        """What every head reads: the encoder's grid and the LSTM's vector, (B, T, ...) flattened to B * T."""
        b, t = obs.shape[:2]
        # The observation is laid out once for the encoder and all heads, and never concatenated with a head's layers.
        flat_obs = obs.flatten(0, 1).contiguous(memory_format=self.encoder.memory_format)
        spatial, feature = self.encoder(flat_obs, scale.flatten(0, 1))
        seq, new_hidden = self.lstm(feature.view(b, t, -1), hidden)
        dist = robot_distances(flat_obs[:, 4:]) if self.config.distance_features else None
        return _Trunk(flat_obs, spatial, seq.reshape(b * t, -1), dist), new_hidden

    def head_logits(self, i: int, trunk: _Trunk, features: torch.Tensor | None) -> torch.Tensor:
        """Robot i's (B * T, S * S) logits; ``features`` its (B * T, F, S, S) feature layers (or None)."""
        skip: tuple = (trunk.flat_obs,)
        if trunk.dist is not None:
            d = trunk.dist
            other = (torch.cat([d[:, :i], d[:, i + 1:]], 1).amin(1, keepdim=True) if d.shape[1] > 1
                     else torch.ones_like(d[:, :1]))
            skip += (torch.cat([d[:, i:i + 1], other], 1),)
        if features is not None:
            skip += (features,)
        return self.heads[i](trunk.spatial, trunk.vector, skip)

    @torch.no_grad()
    def act(
        self,
        obs: torch.Tensor,
        scale: torch.Tensor,
        mask: torch.Tensor,
        hidden: tuple[torch.Tensor, torch.Tensor] | None = None,
        deterministic: bool = False,
        generator: torch.Generator | None = None,
        features: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """One decision step for every robot (``features``: (B, n, F, S, S), as `forward` takes them).

        Args:
            obs: (B, 4 + n, S, S) float (a (B, 1, ...) step axis is also accepted, likewise for scale and mask).
            scale: (B, 1) float metres per pixel.
            mask: (B, n, S * S) bool, or the env's int8 ``info["action_mask"]``; each robot needs an allowed pixel.
            hidden: LSTM state from the previous step, or None at the start of an episode.
            deterministic: argmax instead of sampling.
            generator: randomness for sampling.

        Returns:
            ``(actions, new_hidden)``: actions (B, n) int64 flat pixel indices (row * S + col), inside the mask.
            Distinct goals per robot are the environment's business, not enforced here.
        """
        obs, scale, mask = as_single_step(obs, scale, mask)
        device = self.lstm.weight_hh_l0.device  # a learner on CUDA acting on the env's CPU tensors
        if features is not None and features.dim() == 5:
            features = features[:, None]
        masked, _, _, new_hidden = self(obs.to(device), scale.to(device), mask.to(device), hidden,
                                        None if features is None else features.to(device))
        # Sampled where the inputs (and the generator) are: the same actions whatever device the network is on.
        return sample_masked(masked[:, 0].to(obs.device), mask[:, 0], deterministic, generator), new_hidden

    @torch.no_grad()
    def act_in_turn(self, obs: torch.Tensor, scale: torch.Tensor, mask: torch.Tensor, hidden=None,
                    deterministic: bool = False, generator: torch.Generator | None = None,
                    features_of: Callable[[int, list[int]], torch.Tensor | None] | None = None
                    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """One decision step, the robots choosing in index order: robot i among the pixels robots 0..i-1 did not
        take (where that leaves it any), its feature layers ``features_of(i, earlier robots' actions)`` ((1, F, S,
        S); built after their choices, so its claims can include them). One observation (B = 1); inputs as `act`'s.
        """
        obs, scale, mask = as_single_step(obs, scale, mask)
        if obs.shape[0] != 1:
            raise ValueError(f"act_in_turn takes one observation, got a batch of {obs.shape[0]}")
        device = self.lstm.weight_hh_l0.device
        trunk, new_hidden = self.trunk(obs.to(device), scale.to(device), hidden)
        allowed = as_bool_mask(mask[:, 0])
        actions: list[int] = []
        for i in range(self.config.n_robots):
            feats = None if features_of is None else features_of(i, list(actions))
            logits = self.head_logits(i, trunk, None if feats is None else feats.to(device)).float().to(obs.device)
            free = allowed[:, i].clone()
            free[:, actions] = False
            free = free if bool(free.any()) else allowed[:, i]
            actions.append(int(sample_masked(logits.masked_fill(~free, MASKED_LOGIT), free, deterministic,
                                             generator)[0]))
        return torch.tensor([actions], dtype=torch.int64), new_hidden


def claimed_in_turn(mask: torch.Tensor, label: torch.Tensor, labelled: torch.Tensor) -> torch.Tensor:
    """(..., n, A) masks with each robot's pixels taken by the labels of the robots before it removed (its own
    label kept): the masks an actor acting ``in_turn`` chooses from, with the expert's earlier choices standing in
    for its own (teacher forcing). ``label`` (..., n) int64, ``labelled`` (..., n) bool."""
    onehot = F.one_hot(label, mask.shape[-1]).bool() & labelled[..., None]
    before = (onehot.cumsum(-2) - onehot.long()) > 0
    return (mask & ~before) | onehot


def as_single_step(obs: torch.Tensor, scale: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Single-step inputs without a T axis -> with T = 1; inputs that already have T = 1 pass through."""
    if obs.dim() == 5:
        if obs.shape[1] != 1:
            raise ValueError(f"act takes one step; got obs with T = {obs.shape[1]} (use forward for sequences)")
        return obs, scale, mask
    return obs[:, None], scale[:, None], mask[:, None]


@dataclass(frozen=True)
class CriticConfig(SerializableConfig):
    """MR-SAC critic (Figure 4): Q of the team observation and every robot's action distribution."""

    n_robots: int
    """Number of robots n: 4 + n observation layers plus n action layers."""
    map_size: int = 100
    encoder_channels: tuple[int, ...] = (16, 32, 32)
    """Output channels of the conv blocks; each halves the map (100 -> 50 -> 25 -> 12)."""
    kernel_size: int = 3
    feature_dim: int = 256
    lstm_hidden: int = 256
    lstm_layers: int = 1
    norm: str = "batch"
    """The encoder's normalisation (`NORMS`). Batch norm in an off-policy critic computes the online values on
    batch statistics and the targets on running ones; "layer" or "none" do not."""
    head: str = "scalar"
    """"scalar": the paper's Figure 4, Q of the observation and every robot's action layer; a soft distribution
    in those layers is not its expectation over actions (the network is not linear in them). "pixel": one Q map
    per robot over the pixels, Q(s, a) = sum_i Q_i(s)[a_i], so that Q of a distribution is exactly its
    expectation (a sum); the maps come from upsampling heads like the actor's."""
    head_vector_channels: int = 16
    head_tconv_channels: tuple[int, ...] = (32, 16, 8)
    head_conv_channels: tuple[int, ...] = (8,)
    """"pixel" heads only: as `ActorConfig`'s."""
    shared_head: bool = False
    """"pixel" only: one upsampling head whose output channels are the robots' Q maps, instead of one head per
    robot: a cheaper critic, since the heads work at full resolution (docs/learner.md: what it saves, how it fits)."""

    def __post_init__(self) -> None:
        check_norm("CriticConfig", self.norm)
        if self.shared_head and self.head != "pixel":
            raise ValueError(f"CriticConfig.shared_head needs head 'pixel', got {self.head!r}")
        if self.head not in CRITIC_HEADS:
            raise ValueError(f"CriticConfig.head must be one of {CRITIC_HEADS}, got {self.head!r}")
        if self.head == "pixel" and len(self.head_tconv_channels) < len(self.encoder_channels):
            raise ValueError("CriticConfig.head_tconv_channels needs at least one transposed conv per encoder block "
                             f"({len(self.encoder_channels)}), got {self.head_tconv_channels}")
        for name in ("n_robots", "map_size", "kernel_size", "feature_dim", "lstm_hidden", "lstm_layers"):
            if getattr(self, name) < 1:
                raise ValueError(f"CriticConfig.{name} must be >= 1, got {getattr(self, name)}")
        halving_sizes(self.map_size, len(self.encoder_channels))

    @property
    def obs_channels(self) -> int:
        return 4 + self.n_robots

    @property
    def n_actions(self) -> int:
        return self.map_size * self.map_size


CRITIC_HEADS = ("scalar", "pixel")


class Critic(nn.Module):
    """Soft Q-function of a team action distribution; twin critics are two instances."""

    def __init__(self, config: CriticConfig) -> None:
        super().__init__()
        self.config = config
        pixel = config.head == "pixel"
        in_channels = config.obs_channels + (0 if pixel else config.n_robots)
        self.encoder = MapEncoder(in_channels, config.encoder_channels, config.feature_dim, config.map_size,
                                  config.kernel_size, norm=config.norm)
        self.lstm = nn.LSTM(config.feature_dim, config.lstm_hidden, config.lstm_layers, batch_first=True)
        if pixel:
            n_heads, maps_each = (1, config.n_robots) if config.shared_head else (config.n_robots, 1)
            self.heads = nn.ModuleList(
                _TiledHead(config.lstm_hidden, config.head_vector_channels, self.encoder.out_channels,
                           self.encoder.grid, config.map_size, config.head_tconv_channels, config.head_conv_channels,
                           config.obs_channels, config.kernel_size, out_channels=maps_each) for _ in range(n_heads))
        else:
            self.q = nn.Linear(config.lstm_hidden, 1)

    def q_maps(self, obs: torch.Tensor, scale: torch.Tensor,
               hidden: tuple[torch.Tensor, torch.Tensor] | None = None
               ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """A "pixel" critic's per-robot Q maps: ``(maps (B, T, n, S * S), new_hidden)``; Q of a team action
        distribution is ``(maps * dists).sum((-1, -2))``."""
        cfg = self.config
        if cfg.head != "pixel":
            raise ValueError("q_maps needs a critic with head 'pixel'")
        check_shape("Critic obs", obs, (None, None, cfg.obs_channels, cfg.map_size, cfg.map_size))
        b, t = obs.shape[:2]
        check_shape("Critic scale", scale, (b, t, 1))
        flat_obs = obs.flatten(0, 1).contiguous(memory_format=self.encoder.memory_format)
        spatial, feature = self.encoder(flat_obs, scale.flatten(0, 1))
        seq, new_hidden = self.lstm(feature.view(b, t, -1), hidden)
        vector = seq.reshape(b * t, -1)
        maps = torch.cat([head(spatial, vector, (flat_obs,)) for head in self.heads], dim=1)  # robot-major
        return maps.view(b, t, cfg.n_robots, cfg.n_actions), new_hidden

    def initial_hidden(self, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Zero LSTM state ``(h, c)``, each (lstm_layers, batch, lstm_hidden), on the module's device."""
        ref = self.lstm.weight_hh_l0
        shape = (self.config.lstm_layers, batch, self.config.lstm_hidden)
        return ref.new_zeros(shape), ref.new_zeros(shape)

    def forward(
        self,
        obs: torch.Tensor,
        scale: torch.Tensor,
        action_dists: torch.Tensor,
        hidden: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """Q for a batch of decision sequences.

        Args:
            obs: (B, T, 4 + n, S, S) float binary layers.
            scale: (B, T, 1) float metres per pixel.
            action_dists: (B, T, n, S * S) float, each robot's action distribution: one-hot of the taken action for
                replayed samples, the actor's probabilities for the policy loss (gradients flow through).
            hidden: LSTM state, or None for zeros.

        Returns:
            ``(q, new_hidden)`` with q (B, T) float.
        """
        cfg = self.config
        check_shape("Critic obs", obs, (None, None, cfg.obs_channels, cfg.map_size, cfg.map_size))
        b, t = obs.shape[:2]
        check_shape("Critic scale", scale, (b, t, 1))
        check_shape("Critic action_dists", action_dists, (b, t, cfg.n_robots, cfg.n_actions))
        if cfg.head == "pixel":
            maps, new_hidden = self.q_maps(obs, scale, hidden)
            return (maps * action_dists.to(maps.dtype)).sum((-1, -2)), new_hidden
        actions = action_dists.to(obs.dtype).view(b, t, cfg.n_robots, cfg.map_size, cfg.map_size)
        # Observation and action layers enter the first conv as two parts: no concatenated copy, and no gradient
        # for the observation's channels when the actor's loss differentiates Q by the actions.
        _, feature = self.encoder((obs.flatten(0, 1), actions.flatten(0, 1)), scale.flatten(0, 1))
        seq, new_hidden = self.lstm(feature.view(b, t, -1), hidden)
        return self.q(seq).squeeze(-1), new_hidden
