"""The Engine protocol and what serves it: the abstract Engine (capabilities, options,
cached evaluation, checked results), DemEngine (engines with a force model, solved by the
core's static solver), dynamic-run results, and the entry-point registry that finds backends.
Backends see it through deto_engines.backend. Imports inputs and below.
"""
