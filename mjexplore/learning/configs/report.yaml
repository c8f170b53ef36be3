# The protocol of docs/results.md (python -m mjexplore.experiments.results): paper section 5 on maps never trained on.
# Training maps of the shipped checkpoints: room-32-32-4, maze-32-32-2, random-32-32-10, rooms:1000-1004
# (validation rooms:1999); report.py refuses a test map that a checkpoint's card lists.
maps: [arena, orz201d, AR0402SR, rooms:3000, maze:3001]
robots: [3, 4, 5]
comm_success: [0.8, 0.6]
seeds: 10
time_limit_s: 1200
classic: [nearest, infogain, minpos]
learned_baselines: [dmedrl]
students: ["student", "student=mjexplore/checkpoints/student-v6-{n}robots.pt"]
teacher: mrsac
teacher_baselines: [nearest, infogain]  # with full comm, beside the teacher
noise_map: orz201d
noise_robots: 3
noise_comm_success: 0.8
noise_seeds: 10
range_noise_m: [0.02, 0.05, 0.1]
dropout: [0.05, 0.2]
jobs: 2
work: out/report
docs: docs
checkpoints: mjexplore/checkpoints
table1:  # the paper's Table 1: 12 student variants trained by DAgger, each run 20 times on a validation map
  dagger_config: mjexplore/learning/configs/table1_dagger.yaml
  robots: [3]
  variants: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]
  map: rooms:1999
  runs: 20
  time_limit_s: 900
