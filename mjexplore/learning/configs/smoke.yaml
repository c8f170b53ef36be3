# A tiny map and a few dozen decisions: a full MR-SAC run (rollouts, updates, checkpoints, evaluation)
# in about a minute on a 2-core CPU. It checks the machinery; it is not meant to learn much.
maps: [tiny/four_rooms]
validation_map: tiny/two_rooms
robots: 3
env: {explore: {backend: kinematic, time_limit_s: 200}, max_decisions: 30}
total_env_steps: 48
learning_starts: 12
updates_per_step: 0.25
batch_size: 2
seq_len: 3
checkpoint_every: 4
eval_every: 6
encoder_channels: [8, 8, 8]
feature_dim: 32
lstm_hidden: 32
head_tconv_channels: [8, 4, 4]
head_conv_channels: [4]
seed: 0
