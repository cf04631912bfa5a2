"""DETO_3D's potential file (`read_potentials`): the LAMMPS commands that set the interactions
of every pair of particle types, read as a table and matched against the law this package runs.

A DETO potfile lists `pair_style`/`pair_coeff`, `group NAME type T` lines, `bond_style`, one
`bond_coeff B K r0` per bond type, `create_bonds many G1 G2 B rmin rmax` per pair of groups and
`group NAME delete`. DETO_3D applies it as given after every change of particle types. Here a
case runs one law on every engine, so the file is read as a table K(type_a, type_b) and checked
against harmonic bonds k = k0 chi_a^p chi_b^p (LAMMPS's harmonic energy is K (r - r0)^2, so
k0 = 2 K0); bonds DETO floors (its generator writes max(0.001, K0 (chi_a chi_b)^p)) count as
void. `match_law` says which law the table is, or why it is none; a table that is no law runs
as given (`BondTable`, `interaction.table`) on every engine, with finite-difference
sensitivities.
"""
from dataclasses import dataclass, field

import numpy as np


@dataclass
class PotentialFile:
    path: str
    pair_style: str = ""
    bond_style: str = ""
    bond_coeffs: dict = field(default_factory=dict)     # bond type -> (K, r0)
    pairs: dict = field(default_factory=dict)           # (type_a, type_b), a <= b -> bond type
    cutoff: tuple | None = None                         # (rmin, rmax) of create_bonds
    unread: list = field(default_factory=list)          # (line number, text, why)

    def stiffness(self, a, b):
        """K of the bond between types a and b (None: no bond)."""
        bt = self.pairs.get((min(a, b), max(a, b)))
        return None if bt is None else self.bond_coeffs[bt][0]


def read_potfile(path):
    """PotentialFile of DETO's potfile.dat; lines it cannot place are kept in `unread`."""
    pot, groups = PotentialFile(str(path)), {}
    for no, raw in enumerate(open(path), start=1):
        words = raw.split("#")[0].split()
        if not words:
            continue
        cmd, args = words[0], words[1:]
        if cmd == "pair_style":
            pot.pair_style = " ".join(args)
        elif cmd == "pair_coeff":
            if args[:2] != ["*", "*"] or len(args) > 2:
                pot.unread.append((no, raw.strip(), "pair coefficients per type pair"))
        elif cmd == "group" and len(args) >= 3 and args[1] == "type":
            groups[args[0]] = [int(t) for t in args[2:]]
        elif cmd == "group" and args[1:] == ["delete"]:
            groups.pop(args[0], None)
        elif cmd == "bond_style":
            pot.bond_style = " ".join(args)
        elif cmd == "bond_coeff" and len(args) == 3:
            pot.bond_coeffs[int(args[0])] = (float(args[1]), float(args[2]))
        elif cmd == "create_bonds" and args[:1] == ["many"] and len(args) == 6:
            g1, g2, bt, rmin, rmax = args[1], args[2], int(args[3]), float(args[4]), \
                float(args[5])
            if g1 not in groups or g2 not in groups:
                pot.unread.append((no, raw.strip(), "a group that is not a set of types"))
                continue
            for a in groups[g1]:
                for b in groups[g2]:
                    pot.pairs[(min(a, b), max(a, b))] = bt
            pot.cutoff = (rmin, rmax)
        else:
            pot.unread.append((no, raw.strip(), "not a pair, group, bond or create_bonds line"))
    if not (pot.bond_coeffs or pot.pairs or pot.pair_style or pot.bond_style):
        raise ValueError(f"{path}: no pair_style, bond_style, bond_coeff or create_bonds line: "
                         "not a DETO potential file")
    missing = sorted({bt for bt in pot.pairs.values() if bt not in pot.bond_coeffs})
    if missing:
        raise ValueError(f"{path}: create_bonds uses bond types {missing} without bond_coeff")
    return pot


@dataclass
class Law:
    """What a potential file amounts to: k0 (= 2 K0) of each material, penalty p, the chi of
    each type that is not in the chi map (non-design types, from their bonds), the largest
    relative misfit and DETO's floor coefficient."""
    k0: dict
    penalty: float
    fixed_chi: dict
    misfit: float
    floor: float
    notes: list = field(default_factory=list)


def match_law(pot, type_chi, tolerance=0.02):
    """Law of `pot` for the types of a chi map ({type: (material, chi)}), or ValueError saying
    why it is not harmonic k0_ab chi_a^p chi_b^p with k0_ab = 2 k_a k_b / (k_a + k_b) between
    materials a and b (k0_aa = k_a). The 4-significant-digit coefficients of DETO's generator fit
    to ~1e-3; tolerance 2 %."""
    if pot.pair_style.split()[:1] not in (["zero"], ["none"], []):
        raise ValueError(f"{pot.path}: pair_style {pot.pair_style}: contact forces between "
                         "particles; only bonds (pair_style zero) map to this package's law")
    if pot.bond_style.split() != ["harmonic"]:
        raise ValueError(f"{pot.path}: bond_style {pot.bond_style or '(none)'}: only harmonic "
                         "bonds map to this package's law")
    floor = min(k for k, _ in pot.bond_coeffs.values())
    materials = sorted({m for m, _ in type_chi.values()})
    top = {m: max((t for t in type_chi if type_chi[t][0] == m), key=lambda t: type_chi[t][1])
           for m in materials}
    K0 = {}
    for m, t in top.items():
        K0[m] = pot.stiffness(t, t)
        if K0[m] is None:
            raise ValueError(f"{pot.path}: no bond between two particles of type {t} "
                             f"({m}, chi {type_chi[t][1]:g})")
    # p from each material's solid-against-partly-solid bonds that are not floored
    ratios = [(c, pot.stiffness(t, top[m]) / K0[m]) for t, (m, c) in type_chi.items()
              if 0 < c < 1 and pot.stiffness(t, top[m]) is not None
              and pot.stiffness(t, top[m]) > 1.5 * floor]
    notes = []
    if ratios:
        penalty = float(np.median([np.log(r) / np.log(c) for c, r in ratios]))
    else:           # e.g. levels {0.001, 1}: every bond to void at the floor
        penalty = 2.0
        notes.append("no bond between solid and a partly solid type above the floor fixes the "
                     "penalty: p = 2 (the thesis's) written")
    first = materials[0]
    fixed = {}
    for t in sorted({t for pair in pot.pairs for t in pair} - set(type_chi)):
        k = pot.stiffness(t, top[first])     # non-design types: chi from their bond to solid
        fixed[t] = 1.0 if k is None else float(min(1.0, (k / K0[first]) ** (1.0 / penalty)))
    chi = {**{t: c for t, (_, c) in type_chi.items()}, **fixed}
    mat = {**{t: m for t, (m, _) in type_chi.items()}, **{t: first for t in fixed}}
    misfit = 0.0
    for (a, b), bt in pot.pairs.items():
        if a not in chi or b not in chi:
            continue
        ka, kb = K0[mat[a]], K0[mat[b]]
        want = max(floor, 2 * ka * kb / (ka + kb) * (chi[a] * chi[b]) ** penalty)
        misfit = max(misfit, abs(pot.bond_coeffs[bt][0] - want) / want)
    if misfit > tolerance:
        raise ValueError(f"{pot.path}: bond coefficients differ from K0 (chi_a chi_b)^p "
                         f"(K0 {K0}, p {penalty:.3g}, two materials in series) by up to "
                         f"{100 * misfit:.0f} %: a table of its own")
    return Law({m: 2.0 * k for m, k in K0.items()}, penalty, fixed, misfit, floor, notes)


class BondTable:
    """A potential file run as given: bond ij has k = 2 K(type_i, type_j) (LAMMPS's harmonic
    K (r - r0)^2), the particle types those of the chi map's levels (its `type` column) and, for
    non-design particles, their own. Its sensitivities are finite differences: the table is no
    law in chi."""

    def __init__(self, pot, level_types, fixed_types):
        self.level_types = np.asarray(level_types, dtype=int)
        self.fixed_types = np.asarray(fixed_types, dtype=int)        # (n,), -1: a design one
        size = max([t for pair in pot.pairs for t in pair] + list(self.level_types) +
                   list(self.fixed_types)) + 1
        self.k = np.full((size, size), np.nan)
        for (a, b), bt in pot.pairs.items():
            self.k[a, b] = self.k[b, a] = 2.0 * pot.bond_coeffs[bt][0]

    def types(self, chi_map, chi):
        """The DETO type of every particle at design chi."""
        return np.where(self.fixed_types >= 0, self.fixed_types,
                        self.level_types[chi_map.level_index(chi)])

    def missing(self, bonds, design_mask):
        """Type pairs a bond may take (any level at a design particle) without a coefficient."""
        levels = [int(t) for t in np.unique(self.level_types)]
        design = design_mask[bonds]
        pairs = set()
        if (design[:, 0] & design[:, 1]).any():
            pairs |= {(a, b) for a in levels for b in levels}
        mixed = design[:, 0] ^ design[:, 1]
        other = np.where(design[mixed, 0], bonds[mixed, 1], bonds[mixed, 0])
        pairs |= {(a, int(t)) for t in np.unique(self.fixed_types[other]) for a in levels}
        both = ~design[:, 0] & ~design[:, 1]
        pairs |= {(int(a), int(b)) for a, b in np.unique(self.fixed_types[bonds[both]], axis=0)}
        return sorted({(min(a, b), max(a, b)) for a, b in pairs if np.isnan(self.k[a, b])})

    def stiffness(self, bonds, types):
        return self.k[types[bonds[:, 0]], types[bonds[:, 1]]]
