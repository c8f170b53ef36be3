# Students (Table 1 variant 1) imitating the rollout expert by DAgger on the event-driven world:
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_rollout.yaml --out runs/dagger-rollout-3robots [--resume]
# The expert rolls information gain (weights 1, 2, 2) out to the mission's end for each robot's 3 best frontiers
# (0.70x default information gain, 0.86x its base on 22 event missions: docs/imitation.md). Its labels cost
# 16-190x an information-gain mission's, so the maps are small and medium ones: rooms, mazes, open halls, a game
# map (den312d) and cluttered maps; none of the report's test maps, nor its validation maps.
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, empty-32-32, den312d, "hall:11", "hall:12", "hall:13",
       "maze:10001", "maze:10003", "maze:10005", "rooms:10000"]
robots: 3
expert: "rollout:3,end,1,2,2"
explore:
  backend: event
  comm: {success_prob: 0.8}
iterations: 8
episodes_per_iteration: 12
beta0: 1.0
beta_decay: 0.6
epochs_per_iteration: 2
batch_size: 16
seq_len: 16
lr: 0.001
variant: 1
shared: true
validation_maps: ["rooms:1999", "maze:1998"]
validation_episodes: 2
seed: 0
device: cpu
