# MR-SAC teacher started from the students' expert: teacher_cpu.yaml (event world, layer norm, pixel critics,
# stored LSTM states, the completion reward) with 96 demonstration episodes of `infogain:1,2,2` (the expert the
# shipped students imitate) on the students' training maps, 3000 imitation updates, then MR-SAC with the
# imitation loss kept. The shipped teachers cloned 24 MinPos episodes for 300 updates. Full communication, as the
# teacher is meant to run.
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1,
       "rooms:10000", "maze:10001", "rooms:10002", "maze:10003", "rooms:10004", "maze:10005", "rooms:10006",
       "maze:10007", "rooms:10008", "maze:10009", "rooms:10010", "maze:10011", "rooms:10012", "maze:10013",
       "rooms:10014", "maze:10015"]
validation_map: rooms:1999
robots: 3
env:
  explore: {backend: event, kinematic: {scan_mode: distance, scan_distance_m: 0.25}, time_limit_s: 900}
  max_decisions: 150
  reward: completion
total_env_steps: 20000
buffer_episodes: 300
batch_size: 4
seq_len: 8
learning_starts: 0
updates_per_step: 0.1
checkpoint_every: 250
eval_every: 500
eval_episodes: 4
demo_planner: "infogain:1,2,2"
demo_episodes: 96
bc_updates: 3000
bc_weight: 1.0
lr_actor: 0.0003
rollout_workers: 0
episodes_per_round: 1
overlap_rollouts: false
norm: layer
critic_head: pixel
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
