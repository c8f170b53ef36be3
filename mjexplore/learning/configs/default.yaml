# MR-SAC for a team of 3 on the bundled training maps plus procedural layouts (the paper trains on 3 maps).
# Kinematic backend for speed; the network sizes are the library defaults (see mjexplore/policies/networks.py).
maps: [room-32-32-4, maze-32-32-2, arena, AR0402SR]
procedural_rooms: 8
validation_map: orz201d
robots: 3
env: {explore: {backend: kinematic, time_limit_s: 900}, max_decisions: 200}
total_env_steps: 200000
buffer_episodes: 400
batch_size: 16
seq_len: 8
learning_starts: 2000
updates_per_step: 0.25
checkpoint_every: 500
eval_every: 2000
eval_episodes: 3
rollout_workers: 2
episodes_per_round: 2
seed: 0
