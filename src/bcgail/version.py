"""bcgail's version, in one place (``bcgail.__version__`` and the provenance of runs)."""

__version__ = "0.1.0"
