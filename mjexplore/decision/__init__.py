"""Stage 7, decision: which frontier each robot goes to — the goal `selectors` (one protocol for classic and learned
planners; the classic ones here), and the `observation` a learned planner sees."""
