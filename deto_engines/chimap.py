"""Chi maps (DETO_3D Table 3.1): quantise chi into levels, each level a particle type.

A continuous map keeps chi as is. A level map assigns each particle the nearest level; the
pair table then has one entry per unordered pair of levels, L(L+1)/2 (Eq. 3.19).
"""
import numpy as np


class ChiMap:
    def __init__(self, levels=None, properties=None):
        self.levels = None if levels is None else np.asarray(levels, dtype=float)
        self.properties = properties or {}      # per-level columns (e.g. mass), DETO format
        if self.levels is not None:
            if self.levels.ndim != 1 or len(self.levels) < 2 or np.any(np.diff(self.levels) <= 0):
                raise ValueError("chi map levels must be at least two strictly increasing values")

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
        """Index of the nearest level for each chi (ties go to the lower level)."""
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

    # --- DETO chimap.dat format -------------------------------------------------------------
    @classmethod
    def read(cls, path):
        """Read DETO's chimap.dat ('num_mat', 'PROPERTIES: chi material type ...', rows)."""
        columns, rows = None, []
        for line in open(path):
            line = line.split("#")[0].strip()
            if line.startswith("num_mat") and line.split()[1:2] != ["1"]:
                raise ValueError(f"{path}: '{line}': chi maps of several materials are not "
                                 "supported here; give one material (num_mat 1)")
            if not line or line.startswith("num_mat"):
                continue
            if line.startswith("PROPERTIES:"):
                columns = line.split(":", 1)[1].split()
                continue
            rows.append(line.split())
        if columns is None or "chi" not in columns:
            raise ValueError(f"{path}: no 'PROPERTIES: chi ...' header line")
        if any(len(r) != len(columns) for r in rows):
            raise ValueError(f"{path}: every row needs the {len(columns)} columns {columns}")
        table = {c: [r[k] for r in rows] for k, c in enumerate(columns)}
        if len(set(table.get("material", []))) > 1:
            raise ValueError(f"{path}: materials {sorted(set(table['material']))}: chi maps of "
                             "several materials are not supported here")
        order = np.argsort([float(c) for c in table["chi"]])
        props = {c: np.array([float(table[c][k]) for k in order]) for c in columns
                 if c not in ("chi", "material")}
        return cls([float(table["chi"][k]) for k in order], props)

    def write(self, path, material="homo"):
        if self.continuous:
            raise ValueError("a continuous chi map has no chimap.dat form")
        extra = [c for c in self.properties if c != "type"]
        with open(path, "w") as fh:
            fh.write("num_mat 1\n")
            fh.write("PROPERTIES: chi material type " + " ".join(extra) + "\n")
            for k, chi in enumerate(self.levels):
                vals = " ".join(f"{self.properties[c][k]:.10g}" for c in extra)
                fh.write(f"{chi:.10g} {material} {k + 1} {vals}".rstrip() + "\n")
