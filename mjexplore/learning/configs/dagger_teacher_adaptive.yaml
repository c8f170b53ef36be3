# dagger_teacher_wide.yaml with the stronger expert of the full-comm expert search (docs/imitation.md, "An expert
# for open and narrow maps"): information gain 1, 1, 1 where the robot's map is open, 1, 2, 2 where it is narrow
# (mean wall clearance under 1.2 m). Open maps join the training set (two game maps, eight procedural halls) and
# the validation (hall:15), since the classic planners rank differently there.
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1,
       den312d, ht_chantry, "hall:20", "hall:21", "hall:22", "hall:23", "hall:24", "hall:25", "hall:26", "hall:27"]
procedural_maps: 32
robots: 3
expert: "adaptive:1.2,1,1,1,narrow=1,2,2"
network: teacher
teacher: {head_conv_channels: [8]}
explore:
  backend: event
  comm: {full: true}
iterations: 8
episodes_per_iteration: 48
beta0: 1.0
beta_decay: 0.6
epochs_per_iteration: 2
batch_size: 16
seq_len: 8
lr: 0.001
validation_maps: ["rooms:1999", "maze:1998", "hall:15"]
validation_episodes: 4
seed: 0
device: cpu
