# Regenerate the validation results (docs/validation.md quotes them). `make validate-fast` is
# the subset the tests also exercise; `make validate` runs every shipped study and case.
DETO ?= .venv/bin/deto
PYTHON ?= .venv/bin/python

.PHONY: validate validate-fast
validate-fast:
	$(DETO) study studies/penalty.yaml --quiet
	$(DETO) study studies/geometric_nonlinearity.yaml --quiet --max-iter 40

validate: validate-fast
	$(DETO) run cases/simply_supported_beam.yaml --quiet
	$(DETO) run cases/pinned_beam.yaml --quiet
	$(DETO) run cases/l_shape.yaml --quiet
	$(DETO) study studies/filter.yaml --quiet
	$(DETO) study studies/volume_fraction.yaml --quiet
	$(DETO) study studies/mesh.yaml --quiet
	$(DETO) study studies/material_nonlinearity.yaml --quiet
	$(PYTHON) validation/cross_material.py runs/studies/material-nonlinearity
	$(DETO) study studies/geometric_nonlinearity.yaml --quiet --engine linear --out runs/studies/geometric-nonlinearity-linear
