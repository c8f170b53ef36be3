# The shipped variant-1 students fine-tuned by DAgger on their own states (beta0 0) with a stronger expert for
# rooms and mazes: the adaptive planner with information gain 1, 8, 4 and teammate lead 1 where the robot's map
# is narrow (mean wall clearance under 1.2 m) and even weights 1, 1, 1 in open space. On 24 training missions of
# rooms and mazes its narrow weights took 0.91x nearest's completion time, where 1, 2, 2 took 1.03x; on the 45
# held-out missions (3 robots, 80 % links) the adaptive expert took 0.84x information gain, 1, 2, 2 0.87x
# (docs/imitation.md, "An expert for rooms and mazes"). Maps: dagger_v6_wide.yaml's.
#   mjexplore train dagger --config mjexplore/learning/configs/dagger_v1_narrow.yaml --out runs/narrow-v1-3
# (for --robots N set init_students to the N-robot student).
maps: [room-32-32-4, maze-32-32-2, random-32-32-10, room-64-64-8, empty-32-32, random-64-64-10, warehouse-10-20-10-2-1,
       den312d, ht_chantry, "hall:20", "hall:21", "hall:22", "hall:23", "hall:24", "hall:25", "hall:26", "hall:27"]
procedural_maps: 32
robots: 3
expert: "adaptive:1.2,1,1,1,narrow=1,8,4,1"
explore:
  backend: event
  comm: {success_prob: 0.8}
iterations: 6
episodes_per_iteration: 16
beta0: 0.0
beta_decay: 0.6
epochs_per_iteration: 2
batch_size: 16
seq_len: 16
lr: 0.0003
variant: 1
shared: true
validation_maps: ["rooms:1999", "maze:1998", "hall:15"]
validation_episodes: 2
seed: 0
device: cpu
init_students: mjexplore/checkpoints/student-v1-3robots.pt
