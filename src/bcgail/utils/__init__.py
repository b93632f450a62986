"""Small utilities with no knowledge of learning: atomic file writes, exclusive locks on
run directories, and the expert-normalised score."""
