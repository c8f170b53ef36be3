# dagger_v1_rollout_finetune.yaml with soft labels: each labelled decision's target spreads over the candidates
# rolled out (the base's top 3 and the student's own choice) as a softmax of minus their completion times at 5 s,
# so that near-ties (most decisions: a median gap of 1 s on hall:11) teach little and costly choices much.
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_v1_rollout_soft.yaml \
#       --out runs/ft-rollout-soft [--resume]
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
epochs_per_iteration: 2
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
