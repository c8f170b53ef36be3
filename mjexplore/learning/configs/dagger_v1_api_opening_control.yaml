# The control of dagger_v1_api_opening.yaml: the same rehearsed fine-tune of the shipped v1 students, labelled by
# a frozen copy of those students (asked at every decision, its labels used on the same first 10 as there), so that
# the new labels are the students' own choices: what the rehearsed fine-tune does to the students without rollouts.
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_v1_api_opening_control.yaml \
#       --out runs/ft-api-opening-control [--resume]
maps: ["hall:11", random-32-32-10, "maze:10001", "hall:12", empty-32-32, room-32-32-4, "hall:13", "rooms:10000",
       maze-32-32-2, "hall:14"]
robots: 3
expert: "student=mjexplore/checkpoints/student-v1-3robots.pt"
label_fraction: 1.0
label_first_decisions: 10
validate_expert: true
explore:
  backend: event
  comm: {success_prob: 0.8}
iterations: 6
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
rehearse_share: 0.1
