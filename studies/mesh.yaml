# Thesis Fig. 4.8: the same 135 mm x 38 mm domain on coarser and finer lattices, r_min fixed at
# 1.5 mm (so 1 D, 1.5 D and 2 D).
name: mesh
case: ../cases/simply_supported_beam.yaml
variants:
  - {label: D1.5mm-90x30, set: {geometry.nelx: 90, geometry.nely: 30, geometry.diameter: 1.5e-3}}
  - {label: D1mm-135x45, set: {}}
  - {label: D0.75mm-180x60, set: {geometry.nelx: 180, geometry.nely: 60, geometry.diameter: 7.5e-4}}
output: runs/studies/mesh
