maps: [room-32-32-4, maze-32-32-2, random-32-32-10, empty-32-32, "maze:10001", "maze:10003", "maze:10005", "maze:10007"]
robots: 3
expert: "rollout:3,end,1,2,2"
explore:
  backend: event
  comm: {success_prob: 0.8}
iterations: 4
episodes_per_iteration: 6
beta0: 1.0
beta_decay: 0.6
epochs_per_iteration: 2
batch_size: 16
seq_len: 16
lr: 0.001
variant: 1
shared: true
validation_maps: ["maze:1998"]
validation_episodes: 3
seed: 0
device: cpu
