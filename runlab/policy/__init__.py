"""The residual policy: training with rsl_rl, evaluation, export and the sim2sim player."""
