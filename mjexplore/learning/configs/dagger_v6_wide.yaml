# dagger.yaml (Table 1 variant 6, the shipped students' expert at 80 % links) with the teachers' wider training set
# (two game maps, eight open halls, 32 procedural rooms and mazes) and twice the episodes per iteration: on the
# held-out missions the 4- and 5-robot v6 students lagged their expert (1.03x and 0.97x information gain against
# its 0.93x and 0.89x; benchmarks/results/student_holdout_{4,5}robots_links80.json), after 4-6 iterations of 12.
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1,
       den312d, ht_chantry, "hall:20", "hall:21", "hall:22", "hall:23", "hall:24", "hall:25", "hall:26", "hall:27"]
procedural_maps: 32
robots: 3
expert: "infogain:1,2,2"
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
