"""LIGGGHTS engine: LIGGGHTS as a subprocess fed generated input files."""
from .engine import LiggghtsEngine

__all__ = ["LiggghtsEngine"]
