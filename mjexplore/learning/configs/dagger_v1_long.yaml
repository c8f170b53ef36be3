# Variant-1 DAgger as dagger_v1.yaml, run for 16 iterations: the ablation of more iterations on the same labels and schedule.
# on the event-driven world: rooms, mazes, open halls and cluttered maps; none of the report's unseen maps.
# The expert's weights (distance 2, coordination 2) came out best of the information-gain weights on training maps
# (python benchmarks/expert_search.py; benchmarks/results/expert_search.json).
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1]
procedural_maps: 16
robots: 3
expert: "infogain:1,2,2"
explore:
  backend: event
  comm: {success_prob: 0.8}
iterations: 16
episodes_per_iteration: 12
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
