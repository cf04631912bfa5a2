"""YADE engine: a YADE session in its own process."""
from .engine import YadeEngine

__all__ = ["YadeEngine"]
