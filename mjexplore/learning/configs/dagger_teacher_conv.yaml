# dagger_teacher.yaml with a 3x3 conv (8 channels) after each head's skip, so that a head can weigh its
# feature layers against their neighbourhood before the logit, not only pixel by pixel (an ablation).
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1]
procedural_maps: 16
robots: 3
expert: "infogain:1,2,2"
network: teacher
teacher: {head_conv_channels: [8]}
explore:
  backend: event
  comm: {full: true}
iterations: 8
episodes_per_iteration: 12
beta0: 1.0
beta_decay: 0.6
epochs_per_iteration: 8
batch_size: 16
seq_len: 8
lr: 0.001
validation_maps: ["rooms:1999", "maze:1998"]
validation_episodes: 2
seed: 0
device: cpu
