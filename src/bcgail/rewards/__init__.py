"""Reward models: where the learner's reward comes from."""
