# Distillation smoke run on the records of an MR-SAC smoke run (mjexplore/learning/configs/smoke.yaml): a two-view dataset,
# slim students, two short epochs with a one-episode evaluation. Checks the machinery in well under a minute on a
# 2-core CPU; it is not meant to learn much.
views_per_record: 2
comm: {success_prob: 0.8}
batch_size: 8
seq_len: 4
lr: 0.001
max_epochs: 2
patience: 2
eval_episodes: 1
time_limit_s: 120
max_decisions: 30
backend: kinematic
seed: 0
student_conv_channels: [4, 8, 8, 8]
student_fc_dim: 32
student_rnn_hidden: 32
student_tconv_channels: [8, 8, 4, 4]
student_conv_width: 4
