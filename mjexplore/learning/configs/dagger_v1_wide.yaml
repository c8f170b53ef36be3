# dagger_v6_wide.yaml for Table 1 variant 1 (the default students): the teachers' wider training set (two game
# maps, eight open halls, 32 procedural rooms and mazes) and 24 episodes per iteration. Retrained so, the 4- and
# 5-robot v6 students went from 1.03x to 0.97x and 0.96x information gain on the report's test maps; the shipped
# v1 students for 4 and 5 robots were trained on dagger.yaml's 7 maps and 16 procedural ones.
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1,
       den312d, ht_chantry, "hall:20", "hall:21", "hall:22", "hall:23", "hall:24", "hall:25", "hall:26", "hall:27"]
procedural_maps: 32
robots: 3
expert: "infogain:1,2,2"
explore:
  backend: event
  comm: {success_prob: 0.8}
iterations: 6
episodes_per_iteration: 24
beta0: 1.0
beta_decay: 0.6
epochs_per_iteration: 2
batch_size: 16
seq_len: 16
lr: 0.001
variant: 1
shared: true
validation_maps: ["rooms:1999", "maze:1998", "hall:15"]
validation_episodes: 2
seed: 0
device: cpu
