# Table 1 (the paper's 12 student depths) trained as the shipped students are, on a budget that fits the CPU:
#   python -m mjexplore.learning.table1 --dagger mjexplore/learning/configs/table1_dagger.yaml --robots 3 \
#       --map rooms:1999 --runs 20 --out runs/table1-dagger
# The shipped variant-1 schedule (dagger_v1.yaml) cut to 4 iterations of 8 episodes; `variant` and `robots` are
# set per cell by table1. rooms:1999 is a validation map, never a test map of docs/results.md.
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1]
procedural_maps: 16
robots: 3
expert: "infogain:1,2,2"
explore:
  backend: event
  comm: {success_prob: 0.8}
iterations: 4
episodes_per_iteration: 8
beta0: 1.0
beta_decay: 0.6
epochs_per_iteration: 2
batch_size: 16
seq_len: 16
lr: 0.001
variant: 1
shared: true
validation_maps: ["rooms:1999", "maze:1998"]
validation_episodes: 2
seed: 0
device: cpu
