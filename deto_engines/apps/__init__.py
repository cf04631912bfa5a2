"""What users call: the command line (arguments, cli), the one-call Python API (api), and the
commands built on the optimiser: studies, cross-engine comparisons, load curves and the
sensitivity check. The top of the layers: nothing below imports it.
"""
