"""Reference engine: a numpy/scipy Newton-Raphson static solver of the DETO particle model."""
from .engine import ReferenceEngine

__all__ = ["ReferenceEngine"]
