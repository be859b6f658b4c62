"""Learners compared on the same task (`elegant-mj compare`): the BLN rule, CMA-ES on the BLN
weights, PPO on the Gymnasium environment; the learning criterion and the report."""
