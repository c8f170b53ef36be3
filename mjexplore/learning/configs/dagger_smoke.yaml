# DAgger smoke run: two iterations of two episodes on tiny maps, slim students, one validation episode.
# Checks the machinery (collect, label, train, validate, checkpoint, resume) in about a minute; it learns little.
maps: [tiny/four_rooms, tiny/two_rooms]
robots: 2
expert: infogain
explore:
  backend: event
  comm: {success_prob: 0.8}
  time_limit_s: 120
iterations: 2
episodes_per_iteration: 2
beta0: 1.0
beta_decay: 0.5
epochs_per_iteration: 1
batch_size: 4
seq_len: 4
variant: 1
shared: true
student: {conv_channels: [4, 8, 8, 8], fc_dim: 32, rnn_hidden: 32, tconv_channels: [8, 8, 4, 4], conv_width: 4}
validation_maps: [tiny/offices]
validation_episodes: 1
seed: 0
