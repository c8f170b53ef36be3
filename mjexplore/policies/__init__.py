"""Learned goal-selection policies: the MR-SAC teacher (actor, critic) and the distilled per-robot student."""

from mjexplore.policies.networks import (
    MASKED_LOGIT,
    Actor,
    ActorConfig,
    Critic,
    CriticConfig,
    Hidden,
    MapEncoder,
    SerializableConfig,
    UpsamplingHead,
    masked_policy,
    sample_masked,
)
from mjexplore.policies.student import Student, StudentConfig

__all__ = [
    "MASKED_LOGIT",
    "Actor",
    "ActorConfig",
    "Critic",
    "CriticConfig",
    "Hidden",
    "MapEncoder",
    "SerializableConfig",
    "Student",
    "StudentConfig",
    "UpsamplingHead",
    "masked_policy",
    "sample_masked",
]
from mjexplore.policies.checkpoint import load_actor, load_checkpoint, load_students, save_checkpoint  # noqa: E402
