"""USD stage -> plain scene data (types.py), evaluated at a time code. No GL in here."""

from .stage import StageScene, open_scene

__all__ = ["StageScene", "open_scene"]
