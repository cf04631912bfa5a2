# Regenerate the validation results (docs/validation.md quotes them). `make validate-fast` is
# the subset the tests also exercise; `make validate` runs every shipped study and case.
DETO ?= .venv/bin/deto
PYTHON ?= .venv/bin/python

RESULTS = validation/results
STUDIES = penalty filter volume-fraction mesh geometric-nonlinearity material-nonlinearity \
          material-nonlinearity-30x15 settlement doubly-fixed-beam impact-fracture \
          impact-fracture-45x15
RUNS = simply-supported-beam simply-supported-beam-lammps pinned-beam l-shape two-load-cantilever

.PHONY: validate validate-fast results
validate-fast:
	$(DETO) study studies/penalty.yaml --quiet
	$(DETO) study studies/geometric_nonlinearity.yaml --quiet --max-iter 40

validate: validate-fast
	$(DETO) run cases/simply_supported_beam.yaml --quiet
	$(DETO) run cases/simply_supported_beam.yaml --engine lammps --quiet --out runs/simply-supported-beam-lammps
	$(DETO) run cases/pinned_beam.yaml --quiet
	$(DETO) run cases/l_shape.yaml --quiet
	$(DETO) compare cases/l_shape_deto.yaml --engines reference,lammps,yade,liggghts
	$(PYTHON) validation/held_out.py runs/held-out
	$(PYTHON) validation/one_equilibrium.py
	$(PYTHON) bench/static_solvers.py
	$(DETO) study studies/filter.yaml --quiet
	$(DETO) study studies/volume_fraction.yaml --quiet
	$(DETO) study studies/mesh.yaml --quiet
	$(DETO) study studies/material_nonlinearity.yaml --quiet
	$(PYTHON) validation/cross_material.py studies/material_nonlinearity.yaml
	$(DETO) study studies/material_nonlinearity_30x15.yaml --quiet --resume
	$(PYTHON) validation/cross_material.py studies/material_nonlinearity_30x15.yaml --curve-to 2
	$(PYTHON) validation/sensitivity_past_saturation.py
	$(DETO) study studies/settlement.yaml --quiet
	$(PYTHON) validation/cross_material.py studies/settlement.yaml --curve-to 5
	$(DETO) study studies/doubly_fixed_beam.yaml --quiet --resume
	$(PYTHON) validation/cross_material.py studies/doubly_fixed_beam.yaml --curve-to 2
	$(DETO) study studies/geometric_nonlinearity.yaml --quiet --engine linear --out runs/studies/geometric-nonlinearity-linear
	$(DETO) study studies/impact_fracture.yaml --quiet
	$(PYTHON) validation/impact_pictures.py studies/impact_fracture.yaml
	$(DETO) study studies/impact_fracture_45x15.yaml --quiet --resume
	$(PYTHON) validation/impact_pictures.py studies/impact_fracture_45x15.yaml
	$(DETO) sensitivity-check cases/beam_45x15.yaml --out runs/beam-45x15/sensitivity-check
	$(DETO) sensitivity-check cases/beam_45x15.yaml --scheme central --load-factors 0.2,2 --out runs/beam-45x15/sensitivity-check-central
	$(DETO) run cases/two_load_cantilever.yaml --quiet
	$(DETO) run cases/simply_supported_beam.yaml --quiet --engine lammps --out runs/simply-supported-beam-lammps
	$(DETO) study studies/penalty.yaml --quiet --engine lammps --out runs/studies/penalty-lammps
	$(DETO) study studies/material_nonlinearity_lammps.yaml --quiet
	$(PYTHON) validation/cross_material.py studies/material_nonlinearity_lammps.yaml
	$(DETO) run cases/force_inverter.yaml --quiet
	$(PYTHON) bench/oc_vs_mma.py --engines reference,lammps --csv validation/results/oc_vs_mma.csv
	$(MAKE) results

# The small files docs/validation.md is checked against (tests/test_docs.py): each study's
# summary.json and cross_material.json (under runs/studies/ or, for the studies that keep
# their checkpoints in the repository, validation/) and each run's result.json.
results:
	for s in $(STUDIES); do for d in runs/studies/$$s validation/$$s; do \
	  if [ -f $$d/summary.json ]; then cp $$d/summary.json $(RESULTS)/study-$$s.json; fi; \
	  if [ -f $$d/cross_material.json ]; then \
	    cp $$d/cross_material.json $(RESULTS)/cross-material-$$s.json; fi; done; done
	for r in $(RUNS); do f=runs/$$r/result.json; \
	  if [ -f $$f ]; then cp $$f $(RESULTS)/run-$$r.json; fi; done
