# DME-DRL (He et al. 2020), the paper's learned baseline, for 3 robots (`--robots N` for other teams): MADDPG on the
# event-driven world, on the training maps of the DAgger students (none of the report's unseen maps).
# Sizes for a 2-core CPU: 64 px maps, three stride-2 convolutions, a 6-frame critic history as DME-DRL's.
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1]
procedural_maps: 16
robots: 3
explore:
  backend: event
  comm: {success_prob: 0.8}
network: {obs_size: 32, channels: [16, 32, 32], hidden: 128, history: 6}
episodes: 300
buffer_decisions: 20000
batch_size: 32
learning_starts: 256
updates_per_decision: 2.0
gamma: 0.95
tau: 0.01
lr_actor: 0.0003
lr_critic: 0.001
explore_epsilon: 0.1
entropy_weight: 0.3
area_reward_per_m2: 0.1
time_penalty_per_s: 0.05
validation_maps: ["rooms:1999", "maze:1998"]
validation_every: 10
validation_episodes: 1
seed: 0
