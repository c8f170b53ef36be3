# The shipped variant-1 students fine-tuned by DAgger on their own states (beta0 0: they drive from the start),
# on a wider set of maps than they were trained on: open halls and two game maps beside rooms, mazes and
# cluttered maps; none of the report's test maps, nor its validation maps.
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_v1_finetune.yaml --out runs/ft-v1-3robots [--robots N]
# (with --robots N set init_students to the N-robot student).
maps: [maze-32-32-2, "hall:11", room-32-32-4, "maze:10001", den312d, random-32-32-10, "hall:12", "rooms:10000",
       ht_chantry, "hall:13", "maze:10003", empty-32-32, room-64-64-8, "hall:14", "rooms:10002", random-64-64-10]
robots: 3
expert: "infogain:1,2,2"
explore:
  backend: event
  comm: {success_prob: 0.8}
iterations: 6
episodes_per_iteration: 12
beta0: 0.0
beta_decay: 0.6
epochs_per_iteration: 2
batch_size: 16
seq_len: 16
lr: 0.0003
variant: 1
shared: true
validation_maps: ["rooms:1999", "maze:1998"]
validation_episodes: 2
seed: 0
device: cpu
init_students: mjexplore/checkpoints/student-v1-3robots.pt
