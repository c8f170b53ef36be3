"""Stage 6, navigation: one robot's pursuit of one goal — the `navigator` plans with A* and replans, `control`
follows the path (pure pursuit), `traffic` gives teammates the right of way; `wander` is a reactive controller
for demos."""
