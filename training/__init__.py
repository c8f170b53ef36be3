"""Training loops (MR-SAC teacher, distillation of students). Networks, envs and buffers come from the library."""
