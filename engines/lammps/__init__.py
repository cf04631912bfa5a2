"""LAMMPS engine: the DETO particle model in an in-process LAMMPS instance."""
from .engine import LammpsEngine

__all__ = ["LammpsEngine"]
