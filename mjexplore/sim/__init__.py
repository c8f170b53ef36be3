"""Stage 3, simulation: what moves the robots and reads their sensors. `physics` (MuJoCo dynamics, the reference
for every reported figure), `kinematic` (poses set along commanded arcs; a training speed lever); the LiDAR sweeps
(`lidar`: scans and noise; `rig` and `culling`: the rangefinders read against the walls a sweep can hit; `raycast`:
the same readings cast on the truth grid); the physics robot's `motion` model."""
