"""Stage 11, policies: learned goal selection — the MR-SAC networks (`networks`), the distilled students
(`student`), their checkpoints (`checkpoint`; shipped ones in ``checkpoints/``), the learned planners on the
selector protocol (`planners`) and the planner registry by name (`registry`, which imports torch only when a
learned planner is made)."""
