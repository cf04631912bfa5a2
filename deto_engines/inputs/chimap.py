"""Chi maps (DETO_3D Table 3.1): quantise chi into levels, each level a particle type.

A continuous map keeps chi as is. A level map assigns each particle the nearest level; the
pair table then has one entry per unordered pair of levels, L(L+1)/2 (Eq. 3.19).

Several materials (DETO_3D's `num_mat N`): each particle belongs to one material, each material
has its own levels and its own k0. `MaterialChiMap` numbers the (material, level) pairs as one
list of types, so engines that tabulate per type pair (LAMMPS, LIGGGHTS) use it unchanged.
"""
import numpy as np


class ChiMap:
    def __init__(self, levels=None, properties=None):
        self.levels = None if levels is None else np.asarray(levels, dtype=float)
        self.properties = properties or {}      # per-level columns (e.g. mass), DETO format
        if self.levels is not None:
            if self.levels.ndim != 1 or len(self.levels) < 2 or np.any(np.diff(self.levels) <= 0):
                raise ValueError("chi map levels must be at least two strictly increasing values")
            if not (np.isfinite(self.levels).all() and self.levels[0] >= 0
                    and self.levels[-1] <= 1):
                raise ValueError(f"chi map levels must lie in [0, 1], got "
                                 f"{self.levels.tolist()[:10]}")

    @property
    def continuous(self):
        return self.levels is None

    @classmethod
    def uniform(cls, n_levels, chi_min):
        """n levels: chi_min, then k / (n - 1) for k = 1..n-1 (DETO's 11-level map for n = 11)."""
        levels = np.linspace(0.0, 1.0, n_levels)
        levels[0] = chi_min
        return cls(levels)

    def level_index(self, chi):
        """Index of the nearest level for each chi (ties go to the lower level): the particle
        type, 0-based."""
        chi = np.asarray(chi, dtype=float)
        mids = 0.5 * (self.levels[1:] + self.levels[:-1])
        return np.searchsorted(mids, chi, side="left")

    def quantise(self, chi):
        """The chi an engine actually uses: nearest level, or chi itself when continuous."""
        chi = np.asarray(chi, dtype=float)
        return chi.copy() if self.continuous else self.levels[self.level_index(chi)]

    def pair_index(self, ti, tj):
        """Pair-table index (0-based) of the level pair (ti, tj), order-free, L(L+1)/2 entries."""
        a, b = np.minimum(ti, tj), np.maximum(ti, tj)
        n = len(self.levels)
        return a * n - a * (a - 1) // 2 + (b - a)

    def pair_intensities(self, penalty, floor=0.0):
        """k / k0 = chi_a^p chi_b^p of every pair type, in pair_index order (floor: the least
        chi an engine solves with)."""
        c = np.maximum(self.levels, floor) ** penalty
        ti, tj = np.triu_indices(len(c))
        order = np.argsort(self.pair_index(ti, tj))
        return c[ti[order]] * c[tj[order]]

    @property
    def n_pairs(self):
        n = len(self.levels)
        return n * (n + 1) // 2

    def start(self, value):
        """The start chi for a wanted `value`: itself, or where it is no level the nearest
        level above it. A uniform start is a structure only if it is not void: {0.001, 1} at
        0.5 starts solid (rounding down would start from void, a mixed start from isolated
        solid particles, neither of which holds a load)."""
        if self.continuous or np.any(np.isclose(self.levels, value)):
            return float(value)
        return float(self.levels[min(np.searchsorted(self.levels, value), len(self.levels) - 1)])

    def level_range(self, index):
        """(first, last) type of the levels a type's particle may move between: all of them
        here, its own material's in a MaterialChiMap."""
        index = np.asarray(index)
        return np.zeros_like(index), np.full_like(index, len(self.levels) - 1)

    def bond_ratio(self, bonds):
        """k0 of each bond over the case's k0: 1 with one material."""
        return 1.0

    def raised_to(self, chi_min):
        """This map with levels below chi_min raised to chi_min (DETO writes its void level as
        0.0 and floors the void bonds in its potential file; here void is chi_min on every
        engine). Returns (map, raised levels)."""
        if self.levels is None or self.levels[0] >= chi_min * (1 - 1e-12):
            return self, []
        low = self.levels[self.levels < chi_min * (1 - 1e-12)].tolist()
        if len(low) > 1 or self.levels[1] <= chi_min * (1 + 1e-12):
            raise ValueError(f"levels {low} lie below chi_min {chi_min:g}: only the lowest "
                             "level may be raised to chi_min, and the next one must lie above it")
        return ChiMap(np.r_[chi_min, self.levels[1:]], self.properties), low

    # --- DETO chimap.dat format -------------------------------------------------------------
    @classmethod
    def read(cls, path):
        """Read DETO's chimap.dat of one material ('num_mat 1', 'PROPERTIES: chi material type
        ...', rows); a file of several materials is refused with what to write instead."""
        maps = read_materials(path)
        if len(maps) > 1:
            raise ValueError(f"{path}: materials {sorted(maps)}: a chi map of several materials "
                             "needs design.materials, one entry per material with its particles")
        return next(iter(maps.values()))

    def write(self, path, material="homo"):
        write_materials(path, {material: self})


def read_materials(path):
    """{material name: ChiMap} of DETO's chimap.dat, levels sorted per material, every column
    but chi and material kept as per-level properties (type among them)."""
    columns, rows, n_mat = None, [], None
    for line in open(path):
        line = line.split("#")[0].strip()
        if not line:
            continue
        if line.startswith("num_mat"):
            try:
                n_mat = int(line.split()[1])
            except (IndexError, ValueError):
                raise ValueError(f"{path}: '{line}': num_mat needs a whole number") from None
        elif line.startswith("PROPERTIES:"):
            columns = line.split(":", 1)[1].split()
        elif columns is None:
            raise ValueError(f"{path}: '{line}' before the 'PROPERTIES: chi material type' line")
        else:
            rows.append(line.split())
    if columns is None or columns[:3] != ["chi", "material", "type"]:
        raise ValueError(f"{path}: no 'PROPERTIES: chi material type ...' header line")
    if len(set(columns)) != len(columns):
        raise ValueError(f"{path}: the PROPERTIES columns {columns} name a column twice")
    if any(len(r) != len(columns) for r in rows):
        raise ValueError(f"{path}: every row needs the {len(columns)} columns {columns}")
    names = list(dict.fromkeys(r[1] for r in rows))
    if n_mat is not None and n_mat != len(names):
        raise ValueError(f"{path}: num_mat {n_mat} but the rows name {len(names)} material(s) "
                         f"{names}")
    out = {}
    for name in names:
        mine = sorted((r for r in rows if r[1] == name), key=lambda r: float(r[0]))
        try:
            props = {c: np.array([float(r[k]) for r in mine]) for k, c in enumerate(columns)
                     if c not in ("chi", "material")}
            bad = [c for c, v in props.items() if not np.isfinite(v).all()]
            if bad:
                raise ValueError(f"column {bad[0]} holds a value that is not a finite number")
            out[name] = ChiMap([float(r[0]) for r in mine], props)
        except ValueError as e:
            raise ValueError(f"{path}: material {name}: {e}") from None
    return out


def write_materials(path, maps):
    """DETO's chimap.dat of {material: ChiMap}; types numbered 1.. across the materials."""
    maps = dict(maps)
    if any(m.continuous for m in maps.values()):
        raise ValueError("a continuous chi map has no chimap.dat form")
    extra = sorted({c for m in maps.values() for c in m.properties if c != "type"})
    with open(path, "w") as fh:
        fh.write(f"num_mat {len(maps)}\n")
        fh.write("PROPERTIES: chi material type " + " ".join(extra) + "\n")
        t = 1
        for name, m in maps.items():
            for k, chi in enumerate(m.levels):
                vals = " ".join(f"{m.properties[c][k]:.10g}" for c in extra)
                fh.write(f"{chi:.10g} {name} {t} {vals}".rstrip() + "\n")
                t += 1


class MaterialChiMap(ChiMap):
    """Several materials' chi maps over one particle set: particle i of material m_i takes the
    levels of map m_i, and bond ij has k0 K[m_i, m_j] (ratio to the case's k0). Types are the
    (material, level) pairs numbered material by material, so `levels` lists every material's
    levels in turn (not increasing) and the pair table covers the pairs of types."""

    def __init__(self, maps, material, ratio):
        self.maps = list(maps)
        self.material = np.asarray(material, dtype=int)       # (n,) index into maps
        self.ratio = np.asarray(ratio, dtype=float)           # (M, M) k0 over the case's k0
        kinds = {m.continuous for m in self.maps}
        if len(kinds) > 1:
            raise ValueError("materials need all continuous chi maps or all level maps")
        self.properties = {}
        if kinds == {True}:
            self.levels = None
            return
        self.sizes = np.array([len(m.levels) for m in self.maps])
        self.offsets = np.r_[0, np.cumsum(self.sizes)[:-1]]
        self.levels = np.concatenate([m.levels for m in self.maps])
        self.type_material = np.repeat(np.arange(len(self.maps)), self.sizes)
        self.properties = {c: np.concatenate([m.properties[c] for m in self.maps])
                           for c in set.intersection(*(set(m.properties) for m in self.maps))}

    def level_index(self, chi):
        chi = np.asarray(chi, dtype=float)
        out = np.empty(len(chi), dtype=int)
        for k, m in enumerate(self.maps):
            mine = self.material == k
            out[mine] = self.offsets[k] + m.level_index(chi[mine])
        return out

    def level_range(self, index):
        k = self.type_material[np.asarray(index)]
        return self.offsets[k], self.offsets[k] + self.sizes[k] - 1

    def pair_intensities(self, penalty, floor=0.0):
        c = np.maximum(self.levels, floor) ** penalty
        ti, tj = np.triu_indices(len(c))
        order = np.argsort(self.pair_index(ti, tj))
        ti, tj = ti[order], tj[order]
        return self.ratio[self.type_material[ti], self.type_material[tj]] * c[ti] * c[tj]

    def bond_ratio(self, bonds):
        return self.ratio[self.material[bonds[:, 0]], self.material[bonds[:, 1]]]

    def raised_to(self, chi_min):
        raised = [m.raised_to(chi_min) for m in self.maps]
        return MaterialChiMap([r[0] for r in raised], self.material, self.ratio), \
            [v for r in raised for v in r[1]]
