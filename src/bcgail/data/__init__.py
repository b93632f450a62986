"""Expert demonstrations: the file format, loading and validation."""

from bcgail.data.demonstrations import Demonstrations, load_demos, save_demos

__all__ = ["Demonstrations", "load_demos", "save_demos"]
