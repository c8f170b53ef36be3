# The shipped variant-1 students fine-tuned by DAgger on their own states (beta0 0) with the rollout expert's
# labels (docs/imitation.md): it is 0.86x its base on training maps, most on open halls. Rollout labels cost about
# 1.6 s each, so a random 30 % of the students' decisions are labelled: the same budget buys 3x the episodes.
# No report test map, no pilot evaluation map (benchmarks/results/rollout_pilot/), no validation map is trained on;
# best.pt is chosen on 15 event missions (the expert is not scored on them: 15 of its missions cost an hour).
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_v1_rollout_finetune.yaml \
#       --out runs/ft-rollout [--resume]
maps: ["hall:11", random-32-32-10, "maze:10001", "hall:12", empty-32-32, room-32-32-4, "hall:13", "rooms:10000",
       maze-32-32-2, "hall:14"]
robots: 3
expert: "rollout:3,end,1,2,2"
label_fraction: 0.3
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
