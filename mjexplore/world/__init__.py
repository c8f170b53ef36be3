"""Stage 2, the world: a grid map extruded into a MuJoCo model (MjSpec) with a team of differential-drive robots
and their LiDAR rings (`builder`, `robot`, `lidar`, `spawn`, `names`; the robot MJCF in ``assets/``), and its export
as a mesh (`mesh`)."""
