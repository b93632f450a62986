"""Neural networks and running statistics."""
