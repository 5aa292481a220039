"""Training: the SVBRDF loss, pre-training and guided fine-tuning."""
