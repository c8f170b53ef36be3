# One step of policy improvement over the shipped v1 students (approximate policy iteration): each labelled decision
# rolls the mission out to its end in copies where the students themselves decide from there on, for the student's
# own choice and information gain's top 3; the label departs from the student's choice only where a copy finished at
# least 10 s sooner (`margin=10`), else it is the student's own choice. Hard labels: soft ones over near-ties
# (dagger_v1_api_soft.yaml, a median gap of 2-3 s between the best two copies) made the students drift.
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_v1_api.yaml --out runs/ft-api-margin [--resume]
maps: ["hall:11", random-32-32-10, "maze:10001", "hall:12", empty-32-32, room-32-32-4, "hall:13", "rooms:10000",
       maze-32-32-2, "hall:14"]
robots: 3
expert: "rollout:3,end,1,2,2,margin=10,students"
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
