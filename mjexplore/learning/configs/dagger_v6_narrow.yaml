# dagger_v6_wide.yaml (variant 6 from scratch on the teachers' wider maps, 24 episodes per iteration) with the
# expert for rooms and mazes: the adaptive planner, information gain 1, 8, 4 and teammate lead 1 where the robot's
# map is narrow, 1, 1, 1 in open space (docs/imitation.md, "An expert for rooms and mazes, at 80 % links": on the
# 45 held-out missions 0.84x default information gain with 3 robots and 0.92x with 4, against 0.87x and 0.93x for
# 1, 2, 2). Fine-tuning the shipped v1 student on it did not pass its lead on: this run starts from scratch.
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_v6_narrow.yaml --out runs/student-v6-narrow-3
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1,
       den312d, ht_chantry, "hall:20", "hall:21", "hall:22", "hall:23", "hall:24", "hall:25", "hall:26", "hall:27"]
procedural_maps: 32
robots: 3
expert: "adaptive:1.2,1,1,1,narrow=1,8,4,1"
explore:
  backend: event
  comm: {success_prob: 0.8}
iterations: 8
episodes_per_iteration: 24
beta0: 1.0
beta_decay: 0.6
epochs_per_iteration: 2
batch_size: 16
seq_len: 16
lr: 0.001
variant: 6
shared: true
validation_maps: ["rooms:1999", "maze:1998", "hall:15"]
validation_episodes: 2
seed: 0
device: cpu
