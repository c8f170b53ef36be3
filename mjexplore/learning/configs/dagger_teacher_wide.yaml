# dagger_teacher_conv.yaml with 4x the episodes per iteration on 4x the procedural maps, and 1/4 the epochs (the
# same training cost): the conv teacher reached 0.90 accuracy on its training labels but 0.82 on fresh missions, so
# it lacked data more than updates. Validation on 8 missions (4 per map), as 4 swung by 60 s between iterations.
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1]
procedural_maps: 64
robots: 3
expert: "infogain:1,2,2"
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
validation_maps: ["rooms:1999", "maze:1998"]
validation_episodes: 4
seed: 0
device: cpu
