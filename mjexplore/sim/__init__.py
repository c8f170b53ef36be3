"""Stage 3, simulation: what moves the robots and reads their sensors. `physics` (MuJoCo dynamics, the reference
for every reported figure), `kinematic` (poses set along commanded arcs; a training speed lever), `event` (robots on the motion model's
timetables between events; the faster lever); the LiDAR sweeps
(`lidar`: scans and noise; `rig` and `culling`: the rangefinders read against the walls a sweep can hit; `raycast`:
the same readings cast on the truth grid); the physics robot's `motion` model."""

BACKENDS = ("physics", "kinematic", "event")
"""The simulation backends a config may name: "physics" (the reference), "kinematic" and "event" (fast, for
training)."""


def check_backend(label: str, backend: str) -> None:
    """ValueError naming ``label`` (a config's field, ``EnvConfig.backend``, or a flag) unless ``backend`` is one of
    `BACKENDS`: every config and flag checks alike."""
    if backend not in BACKENDS:
        names = ", ".join(map(repr, BACKENDS[:-1])) + f" or {BACKENDS[-1]!r}"
        raise ValueError(f"{label} must be {names}, got {backend!r}")
