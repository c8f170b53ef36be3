"""Stage 8, the mission: a team exploring, decision to decision — the `runner` (`Exploration`, `explore`) wires
simulation, mapping, `comm` (links within range that succeed, outages), decisions and navigation, and keeps the
metrics; `activity` counts each robot's idle and stuck time."""
