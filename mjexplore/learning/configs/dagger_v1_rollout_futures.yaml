# dagger_v1_rollout_rehearse.yaml with labels the students can learn: the rollout expert scores each candidate by
# its mean completion time over 3 fresh futures (link draws and noise of their own, the same for every candidate)
# instead of the mission's own future, which it would otherwise exploit and no student can see (docs/imitation.md,
# "Where the rollout's lead comes from"). A label costs 3x the rehearsed run's.
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_v1_rollout_futures.yaml \
#       --out runs/ft-rollout-futures [--resume]
maps: ["hall:11", random-32-32-10, "maze:10001", "hall:12", empty-32-32, room-32-32-4, "hall:13", "rooms:10000",
       maze-32-32-2, "hall:14"]
robots: 3
expert: "rollout:3,end,1,2,2,futures=3"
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
