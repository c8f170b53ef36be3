# MR-SAC teacher shipped in mjexplore/checkpoints/ (mjexplore/learning/ship.py sets `robots` to 3, 4 and 5).
# Sized for a 2-core CPU: a slim network, short sequences, MinPos demonstrations + behaviour cloning first
# (mjexplore/learning/demos.py), then MR-SAC with a small imitation term. Kinematic backend, distance-triggered LiDAR.
# Training maps never appear in the report (docs/results.md); validation on a procedural layout.
maps: [room-32-32-4, maze-32-32-2, random-32-32-10]
procedural_rooms: 5
validation_map: rooms:1999
robots: 3
env:
  explore: {backend: kinematic, kinematic: {scan_mode: distance, scan_distance_m: 0.25}, time_limit_s: 900}
  max_decisions: 150
total_env_steps: 600
buffer_episodes: 200
batch_size: 8
seq_len: 4
learning_starts: 0
updates_per_step: 0.2
checkpoint_every: 25
eval_every: 60
eval_episodes: 2
demo_planner: minpos
demo_episodes: 24
bc_updates: 300
bc_weight: 1.0
lr_actor: 0.0001
rollout_workers: 0
episodes_per_round: 1
encoder_channels: [8, 16, 16]
feature_dim: 64
lstm_hidden: 64
head_tconv_channels: [8, 8, 4]
head_conv_channels: [4]
distance_features: true
seed: 0
