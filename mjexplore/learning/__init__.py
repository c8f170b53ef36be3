"""Stage 12, learning: MR-SAC training of the teacher (`train_sac`, `sac`, `replay`, `rollout`, `workers`, `demos`),
distillation into students (`distill_data`, `distill`, `table1`) and shipping them (`ship`); configs in ``configs/``.
Networks, envs and buffers come from the earlier stages."""
