# DME-DRL smoke run: a tiny map, two robots, a few episodes with small networks. Checks the machinery (acting,
# replay, MADDPG updates, validation, checkpoints, resume) in well under a minute; it is not meant to learn.
maps: [tiny/four_rooms]
robots: 2
network: {obs_size: 32, channels: [4, 8], hidden: 16, history: 3, redecide_after_new_m2: 10.0}
explore: {time_limit_s: 120}
episodes: 3
buffer_decisions: 500
batch_size: 4
learning_starts: 4
updates_per_decision: 0.5
validation_maps: [tiny/two_rooms]
validation_every: 2
seed: 0
