# MR-SAC teacher sized for training at scale on a 2-core CPU: the shipped teacher (teacher.yaml: same maps,
# demonstrations, imitation and network widths) on the event backend, with one core for a rollout worker and one
# for the learner. What each choice costs and gives: docs/learner.md (benchmarks/bench_learner.py).
# - batch 4 x 8 = 32 decisions (fewer images than 8 x 4, longer sequences for the LSTMs);
# - no 3x3 conv after the heads' observation skip (head_conv_channels: []);
# - one torch thread, channels-last conv stacks, the learner on CUDA when there is one (device: auto);
# - the rollout worker collects the next episode while the learner updates (overlap_rollouts: one round behind);
# - the "completion" reward: its return orders planners as their completion times do (benchmarks/reward_order.py);
# - layer norm in the encoders (the same in training and acting: no TD-target bias) and per-robot Q maps in the
#   critics (critic_head: pixel), so that Q of the policy's distributions is exactly their expectation;
# - training windows start the actor's LSTM from the state it acted in (stored_hidden), not from zeros.
# critic_shared_head (one upsampling head for the three Q maps) would make an update about 1.3x cheaper, but such a
# critic fitted a fixed policy's values worse (benchmarks/critic_heads.py), so each robot keeps its own head.
maps: [room-32-32-4, maze-32-32-2, random-32-32-10]
procedural_rooms: 5
validation_map: rooms:1999
robots: 3
env:
  explore: {backend: event, kinematic: {scan_mode: distance, scan_distance_m: 0.25}, time_limit_s: 900}
  max_decisions: 150
  reward: completion
total_env_steps: 100000
buffer_episodes: 200
batch_size: 4
seq_len: 8
learning_starts: 0
updates_per_step: 0.1
checkpoint_every: 1000
eval_every: 1000
eval_episodes: 4
demo_planner: minpos
demo_episodes: 24
bc_updates: 300
bc_weight: 1.0
lr_actor: 0.0001
rollout_workers: 1
episodes_per_round: 1
overlap_rollouts: true
norm: layer
critic_head: pixel
critic_shared_head: true
stored_hidden: true
encoder_channels: [8, 16, 16]
feature_dim: 64
lstm_hidden: 64
head_tconv_channels: [8, 8, 4]
head_conv_channels: []
distance_features: true
device: auto
torch_threads: 1
channels_last: true
seed: 0
lr_alpha: 0.003
