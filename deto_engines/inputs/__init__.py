"""From files to a Model: the case reader (YAML, every bad value a CaseError naming its key),
start designs, DETO_3D and DETO_2D decks, LAMMPS potential files, chi maps, objective
expressions, and the Model, the arrays every engine and the optimiser work on. Imports
physics and below.
"""
