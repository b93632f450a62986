"""On-policy learners and the one training loop they share."""
