"""The case's unit system: stated once (`units:` in the case), used in every label.

deto computes in whatever consistent units the case's numbers are written in; the engines
rescale internally and answer in the same units. `units` only names them, so that figures,
`result.json` and `history.csv` say what a number is. A system is named (SI, mm-N-s) or given
as {length, force, time}; every other unit is derived from these three. A case that states
none is labelled in words ("energy (case units)"), never with a guessed unit.
"""
from dataclasses import dataclass

NAMED = {"SI": ("m", "N", "s"), "mm-N-s": ("mm", "N", "s")}
# units that have a name of their own, keyed by (length, force, time)
SPECIAL = {("m", "N", "s"): {"energy": "J", "stress3": "Pa", "mass": "kg"},
           ("mm", "N", "s"): {"energy": "mJ", "stress3": "MPa", "mass": "t"}}
DIMENSIONS = ("none", "length", "force", "time", "energy", "stiffness", "velocity", "mass",
              "stress")
# what each objective measures; an expression measures what its formula says
OBJECTIVE_DIMENSIONS = {"compliance": "energy", "strain_energy": "energy", "work": "energy",
                        "kinetic_energy": "energy", "fracture_energy": "energy",
                        "flow_energy": "energy", "displacement": "length"}


@dataclass(frozen=True)
class Units:
    length: str | None = None          # None: the case states no units
    force: str | None = None
    time: str | None = None
    name: str | None = None

    @property
    def stated(self):
        return self.length is not None

    def of(self, dimension, dim=3):
        """The unit of `dimension` ('' for none; stress per unit thickness in 2D, where the
        particle volume is an area), or the dimension in words when the case states none."""
        if dimension == "none":
            return ""
        if not self.stated:
            return f"{dimension} (case units)" if dimension != "stress" or dim == 3 else \
                "stress (case units, force per length: 2D)"
        L, F, T = self.length, self.force, self.time
        special = SPECIAL.get((L, F, T), {})
        return {"length": L, "force": F, "time": T,
                "energy": special.get("energy", f"{F}·{L}"),
                "stiffness": f"{F}/{L}", "velocity": f"{L}/{T}",
                "mass": special.get("mass", f"{F}·{T}²/{L}"),
                "stress": (special.get("stress3", f"{F}/{L}²") if dim == 3 else f"{F}/{L}")
                }[dimension]

    def label(self, what, dimension, dim=3):
        """'what [unit]' or 'what' for a pure number: axis labels, column headings."""
        unit = self.of(dimension, dim)
        if not unit:
            return what
        return f"{what} [{unit}]" if self.stated else f"{what}, {unit}"

    def describe(self):
        """The system in one line (result.json, report pages)."""
        if not self.stated:
            return "not stated (the case sets no `units`)"
        base = f"length {self.length}, force {self.force}, time {self.time}"
        return f"{self.name} ({base})" if self.name else base


def parse_units(value, fail):
    """`units:` of a case: a named system or {length, force, time}; fail(expected, got)."""
    if value is None:
        return Units()
    if isinstance(value, str):
        if value not in NAMED:
            fail(f"one of {sorted(NAMED)} or {{length, force, time}}", value)
        return Units(*NAMED[value], name=value)
    if not isinstance(value, dict) or set(value) != {"length", "force", "time"} or \
            not all(isinstance(v, str) and v.strip() and len(v) <= 12 and v.isprintable()
                    for v in value.values()):
        fail("a named system (SI, mm-N-s) or {length, force, time}, each a short unit name",
             value)
    return Units(value["length"].strip(), value["force"].strip(), value["time"].strip())


def objective_dimension(simulations):
    """The dimension of J = sum w_s C_s: the simulations' common one, 'none' when they differ
    or one is an expression (a weighted sum of unlike quantities has no unit)."""
    dims = {OBJECTIVE_DIMENSIONS.get(s.objective, "none") for s in simulations
            if getattr(s, "weight", 1.0) != 0}
    return dims.pop() if len(dims) == 1 else "none"
