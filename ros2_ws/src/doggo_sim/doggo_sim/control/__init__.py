"""Model-based controllers that both the learning side (warm start, distillation, the trainer's
config) and the experiments (evaluate, report) use: below both, so imports flow one way."""
