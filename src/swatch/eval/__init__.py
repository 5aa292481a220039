"""Evaluation: baselines, metrics and the paper's Table 1 protocol."""
