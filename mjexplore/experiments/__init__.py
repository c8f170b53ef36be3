"""Stage 13, experiments: one run and the results table (`runs`), sweeps over maps x planners x teams x links x
seeds in local processes (`sweep`) or on Ray (`ray_backend`), their summary and figures (`report`), and the paper's
comparison on unseen maps (`results`, which writes ``docs/results.md``)."""
