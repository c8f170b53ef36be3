# dagger_v1_api.yaml where its labels differ from the students': each robot's first 10 decisions of a mission
# (the team's opening split, where the student-continued rollouts depart from the students; later they mostly keep
# course), every one of them labelled, scored over 2 fresh futures of their own (no knowledge of the mission's future
# link draws), with a tenth of the shipped run's labels rehearsed (`rehearse_share: 0.1` of `runs/dagger-v1-3`, made
# by `mjexplore train dagger --config mjexplore/learning/configs/dagger_v1.yaml --out runs/dagger-v1-3`).
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_v1_api_opening.yaml --out runs/ft-api-opening \
#       [--resume]
maps: ["hall:11", random-32-32-10, "maze:10001", "hall:12", empty-32-32, room-32-32-4, "hall:13", "rooms:10000",
       maze-32-32-2, "hall:14"]
robots: 3
expert: "rollout:3,end,1,2,2,futures=2,margin=10,students"
label_fraction: 1.0
label_first_decisions: 10
validate_expert: false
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
