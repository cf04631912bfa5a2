"""Processes and MPI: how engines run in other processes (own session, killed with their
parent, errors quoting their output) and how an mpirun launch is split into ranks and groups.
Imports only common.
"""
