# dagger_v1_rollout_soft.yaml with the rollout expert continued by the students themselves (`,students`): each
# labelled decision rolls the mission out to its end in copies where the students, not information gain, decide from
# there on, for the student's own choice and information gain's top 3. A label then departs from the students' choice
# only where a copy finished sooner: one step of policy improvement over the current students (approximate policy
# iteration), so that they learn corrections of their own policy instead of another planner's.
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_v1_api_soft.yaml --out runs/ft-api [--resume]
# Soft labels at 5 s, as dagger_v1_rollout_soft.yaml: its validation drifted as that run's did (docs/imitation.md).
maps: ["hall:11", random-32-32-10, "maze:10001", "hall:12", empty-32-32, room-32-32-4, "hall:13", "rooms:10000",
       maze-32-32-2, "hall:14"]
robots: 3
expert: "rollout:3,end,1,2,2,students"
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
