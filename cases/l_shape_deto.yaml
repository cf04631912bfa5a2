# DETO_3D's documented L-shape example (DETO documentation, section 4.1), as its input deck sets
# it up, in SI units on a lattice of 1 m disks:
# - `lattice hex 1.0` filling a 50 x 50 square minus its [20, 50] x [20, 50] corner: 1892
#   particles, read here from data/l_shape_deto.csv (rows sqrt(3)/2 apart, odd rows shifted 1/2);
# - bonds between neighbours 0.9..1.1 apart (create_bonds many ... 0.9 1.1): bond_cutoff 1.1;
# - harmonic bonds with LAMMPS K = 100 (chi_i chi_j)^2, i.e. k0 = 2 K = 200 N/m, p = 2;
# - the top row (y >= 49) clamped (setforce 0 0 0), the pad x >= 49, 7.2 <= y <= 8.8 (three
#   particles) loaded with addforce 0 -0.1 0 each; both sets are non-design particles at chi 1
#   (type 12);
# - DETO's chimap.dat: 11 levels 0.001, 0.1, ..., 1.0; move limit 0.1, volume fraction 0.5.
# DETO_3D minimises the bond energy ebond; under this dead load in the linear range
# ebond = U* = F.u - U, which this project minimises as `compliance`. DETO_3D's docs give no
# filter; 1.5 D is this project's default.
name: l-shape-deto
units: SI
engine: reference
geometry:
  lattice: file
  file: data/l_shape_deto.csv
  diameter: 1.0
interaction: {potential: harmonic, k0: 200.0, bond_cutoff: 1.1}
design:
  volume_fraction: 0.5
  penalty: 2
  chi_min: 1.0e-3
  chi_map: {file: data/l_shape_deto_chimap.dat}
  fixed:
    - {select: {box: [[null, null], [49.0, null]]}, chi: 1.0}
    - {select: {box: [[49.0, null], [7.2, 8.8]]}, chi: 1.0}
filter: {radius: 1.5}
supports:
  - {select: {box: [[null, null], [49.0, null]]}, fix: [x, y]}
simulations:
  - name: load
    loads: [{select: {box: [[49.0, null], [7.2, 8.8]]}, force: [0.0, -0.3]}]
    objective: compliance
# with 11 levels OC keeps boundary particles hopping between levels (J moves by ~0.2 % from one
# iteration to the next after ~30): the objective rule stops at 0.3 % over 10 iterations
optimiser: {move_limit: 0.1, max_iterations: 200, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 3.0e-3}
output: {directory: runs/l-shape-deto, dump_every: 0}
