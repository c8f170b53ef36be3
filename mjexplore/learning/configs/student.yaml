# Students shipped in mjexplore/checkpoints/ (mjexplore/learning/ship.py): Table 1's layer counts, widths slimmed for a 2-core CPU.
# The dataset replays the teacher run's records under 80 % link success (one view per record, three epochs: a CPU budget).
views_per_record: 1
comm: {success_prob: 0.8}
batch_size: 32
seq_len: 4
lr: 0.001
max_epochs: 3
patience: 2
eval_episodes: 1
time_limit_s: 900
max_decisions: 0
backend: kinematic
seed: 0
student_conv_channels: [8, 16, 16, 16]
student_fc_dim: 128
student_rnn_hidden: 64
student_tconv_channels: [16, 8, 8, 4]
student_conv_width: 4
student_distance_features: true
