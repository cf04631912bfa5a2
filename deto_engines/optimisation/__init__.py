"""The optimiser and what it needs: objectives and their sensitivities (direct, adjoint,
finite differences over a pool of engines), the filter and design map, OC and MMA, local
volume limits and the 0-1 design a run ends with. Talks to engines only through the protocol.
"""
