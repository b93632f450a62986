"""CarRacingFast-v0: the paper's pixel domain, batched in NumPy (the env, its track, its
drawing, the comparison with gymnasium's CarRacing-v3, and its registration). Importing
this package loads nothing heavy; Box2D comes with ``bcgail.envs.carracing.env``."""
