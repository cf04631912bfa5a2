"""The mechanics of a bonded particle network, the same for every engine: the bond laws,
forces and energies in the deformed configuration, internal units, the mechanism check, the
exact tangent and its linear solvers, the one static solver (equilibrium), and the granular
contact law. Imports common and parallel.
"""
