# dagger_v1_rollout_soft.yaml with rehearsal: the shipped students' own DAgger labels (14 k decisions labelled by
# infogain:1,2,2, from `mjexplore train dagger --config mjexplore/learning/configs/dagger_v1.yaml --out
# runs/dagger-v1-3`) join every iteration's training, so that the fine-tune does not drift from what they learned;
# one epoch per iteration over them all.
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_v1_rollout_rehearse.yaml \
#       --out runs/ft-rollout-rehearse [--resume]
maps: ["hall:11", random-32-32-10, "maze:10001", "hall:12", empty-32-32, room-32-32-4, "hall:13", "rooms:10000",
       maze-32-32-2, "hall:14"]
robots: 3
expert: "rollout:3,end,1,2,2"
label_fraction: 0.3
soft_label_tau_s: 5.0
validate_expert: false
explore:
  backend: event
  comm: {success_prob: 0.8}
iterations: 8
episodes_per_iteration: 10
beta0: 0.0
beta_decay: 0.6
epochs_per_iteration: 1
batch_size: 16
seq_len: 16
lr: 0.0003
variant: 1
shared: true
validation_maps: ["rooms:1999", "maze:1998", "hall:15"]
validation_episodes: 5
seed: 0
device: cpu
init_students: mjexplore/checkpoints/student-v1-3robots.pt
rehearse: runs/dagger-v1-3
