"""Foundations every layer uses: the error types (a case's file, key and expectation; an
engine's name, message and fix), the rules that keep input data as data (trust), units and
their labels, and the particle lattices (geometry). Imports nothing else of the package.
"""
