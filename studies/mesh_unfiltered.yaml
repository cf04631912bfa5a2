# Thesis Fig. 4.9: the lattices of studies/mesh.yaml (Fig. 4.8) without the filter. The thesis
# finds the topology changing with the mesh, and no checkerboard in any DETO design.
name: mesh-unfiltered
case: ../cases/simply_supported_beam.yaml
variants:
  - {label: D1.5mm-90x30, set: {geometry.nelx: 90, geometry.nely: 30, geometry.diameter: 1.5e-3,
                                filter.radius: 0.0}}
  - {label: D1mm-135x45, set: {filter.radius: 0.0}}
  - {label: D0.75mm-180x60, set: {geometry.nelx: 180, geometry.nely: 60,
                                  geometry.diameter: 7.5e-4, filter.radius: 0.0}}
output: runs/studies/mesh-unfiltered
