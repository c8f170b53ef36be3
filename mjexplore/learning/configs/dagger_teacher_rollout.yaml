# dagger_teacher_conv.yaml with the rollout expert labelling: each robot's best 3 frontiers (information gain
# 1,2,2) scored by simulating the team to the mission's end, robot by robot, each copy starting from the goals the
# earlier robots were just labelled with (Bertsekas's multiagent rollout). With full communication the copies
# replay no link draws a robot could not know, only sensor noise. A label costs up to 3 missions' rest on the
# event world, so an iteration costs tens of minutes of one core (docs/imitation.md).
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1]
procedural_maps: 16
robots: 3
expert: "rollout:3,end,1,2,2"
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
