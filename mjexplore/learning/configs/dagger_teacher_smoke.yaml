# Teacher DAgger smoke run: the MR-SAC actor (slim) imitating information gain on tiny maps with full
# communication, two iterations of two episodes. Checks the machinery in about a minute; it learns little.
maps: [tiny/four_rooms, tiny/two_rooms]
robots: 2
expert: infogain
network: teacher
teacher: {encoder_channels: [4, 8, 8], feature_dim: 16, lstm_hidden: 16, head_tconv_channels: [4, 4, 4]}
explore:
  backend: event
  comm: {full: true}
  time_limit_s: 120
iterations: 2
episodes_per_iteration: 2
beta0: 1.0
beta_decay: 0.5
epochs_per_iteration: 1
batch_size: 4
seq_len: 4
validation_maps: [tiny/offices]
validation_episodes: 1
seed: 0
