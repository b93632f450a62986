"""The Key-Door grid world (the env, batched in NumPy, and its registrations) and its
optimal A* expert."""
