"""bcgail: GAIL augmented with behaviour cloning for sample-efficient imitation learning."""

__version__ = "0.1.0"
