# The DAgger teacher (dagger_teacher_conv.yaml, shipped as mrsac-3robots.pt) fine-tuned on its own states with
# rollout labels: it drives (beta 0) and the rollout expert labels half its decisions (each robot's best 3
# frontiers by information gain 1,2,2, scored by simulating the team to the mission's end, robot by robot): an
# expert far ahead of its base with full communication (docs/imitation.md). init_teacher names the shipped file,
# which shipping this run's result overwrites: a later fresh start would then begin from the fine-tuned teacher.
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1]
procedural_maps: 16
robots: 3
expert: "rollout:3,end,1,2,2"
network: teacher
teacher: {head_conv_channels: [8]}
init_teacher: mjexplore/checkpoints/mrsac-3robots.pt
explore:
  backend: event
  comm: {full: true}
iterations: 6
episodes_per_iteration: 8
beta0: 0.0
beta_decay: 0.6
label_fraction: 0.5
epochs_per_iteration: 4
batch_size: 16
seq_len: 8
lr: 0.0003
validation_maps: ["rooms:1999", "maze:1998"]
validation_episodes: 2
seed: 0
device: cpu
