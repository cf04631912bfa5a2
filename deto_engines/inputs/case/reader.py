"""Typed access to a case's mapping by the declarations of schema.py: every value checked
against its Key, every error a CaseError naming the file, the dotted key and what was expected.
"""
from dataclasses import replace

import logging
import math

from ...common.errors import CaseError
from ...common.trust import input_file
from .schema import MAX_INTEGER, MAX_PARTICLES, REQUIRED

log = logging.getLogger(__name__)


class Reader:
    """Typed access to a nested mapping that reports errors with their dotted key."""

    SIMPLE = ("number", "integer", "choice", "flag", "label")     # the kinds read() reads

    def __init__(self, path):
        self.path = path
        self.warnings = []

    def fail(self, key, expected, got=None):
        raise CaseError(self.path, key, expected, got)

    def unused(self, data, section, keys, prefix, why):
        """Keys that are valid in the format but do nothing here (e.g. `a` under a harmonic
        potential): checked as their declaration says, kept, so that a study may switch
        potentials or lattices, and reported, so that a typo'd intent is not silent."""
        for k in keys:
            if k in data:
                if section[k].kind in self.SIMPLE:
                    self.read(data, section, k, prefix)
                elif section[k].kind == "path" and (not isinstance(data[k], str) or
                                                    not data[k]):
                    self.fail(f"{prefix}.{k}", "a file name", data[k])
                text = f"{self.path or '(case)'}: {prefix}.{k} is ignored ({why})"
                self.warnings.append(text)
                log.warning(text)

    def section(self, data, key, section):
        """data as the mapping `section` declares: no unknown key, every required one."""
        return self.mapping(data, key, tuple(section.keys), section.required)

    def mapping(self, data, key, allowed, required=()):
        if not isinstance(data, dict):
            self.fail(key, "a mapping", data)
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            self.fail(f"{key}.{unknown[0]}" if key else unknown[0],
                      f"one of the known keys {sorted(allowed)}", "unknown key")
        for r in required:
            if r not in data:
                self.fail(f"{key}.{r}" if key else r, "a value (required)", None)
        return data

    def number(self, data, key, prefix, default=REQUIRED, lo=None, hi=None, integer=False,
               positive=False, allow_none=False):
        full = f"{prefix}.{key}" if prefix else key
        if key not in data or (data[key] is None and allow_none):
            if default is REQUIRED:
                self.fail(full, "a number (required)")
            return default
        v = data[key]
        kind = "an integer" if integer else "a number"
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(full, kind, v)
        if isinstance(v, int) and abs(v) > MAX_INTEGER:     # 10**400: no float holds it
            self.fail(full, f"{kind} of magnitude at most {MAX_INTEGER:.0e}", v)
        if not math.isfinite(v):        # NaN fails every comparison below: refuse it here
            self.fail(full, f"a finite {kind[3 if integer else 2:]}", v)
        if integer and int(v) != v:
            self.fail(full, kind, v)
        if positive and not v > 0:
            self.fail(full, f"{kind} > 0", v)
        if lo is not None and v < lo or hi is not None and v > hi:
            self.fail(full, f"{kind} in [{lo}, {hi}]", v)
        return int(v) if integer else float(v)

    def file(self, value, key, base, expected):
        """An input file the case names (relative to its folder): resolved, a regular file of
        bounded size (trust.input_file)."""
        if not isinstance(value, str) or not value:
            self.fail(key, expected, value)
        return input_file(base / value, self.path, key, expected)

    def label(self, value, key):
        """A name (of the case, a simulation): a non-empty printable string, one line."""
        if not isinstance(value, str) or not value.strip() or len(value) > 200 or \
                any(not c.isprintable() for c in value):
            self.fail(key, "a non-empty printable string of at most 200 characters", value)
        return value

    def text(self, data, section, key, prefix):
        """A text key's value (a formula, an engine's expression): a string."""
        if not isinstance(data[key], str):
            self.fail(f"{prefix}.{key}", section[key].doc + " (a string)", data[key])
        return data[key]

    def flag(self, data, key, prefix, default=False):
        value = data.get(key, default)
        if not isinstance(value, bool):
            self.fail(f"{prefix}.{key}", "true or false", value)
        return value

    def choice(self, data, key, prefix, choices, default=REQUIRED):
        full = f"{prefix}.{key}" if prefix else key
        if key not in data:
            if default is REQUIRED:
                self.fail(full, f"one of {list(choices)} (required)")
            return default
        if data[key] not in choices:
            self.fail(full, f"one of {list(choices)}", data[key])
        return data[key]

    def vector(self, value, key, length=None, allow_none=False):
        ok = isinstance(value, (list, tuple)) and all(
            (x is None and allow_none) or (isinstance(x, (int, float)) and not isinstance(x, bool)
                                           and math.isfinite(x))
            for x in value)
        if not ok or (length is not None and len(value) != length):
            what = f"a list of {length} numbers" if length else "a list of numbers"
            self.fail(key, what + (" (finite; null = free)" if allow_none else " (finite)"), value)
        return [None if x is None else float(x) for x in value]

    def selection(self, value, key, dim):
        self.mapping(value, key, ("nearest", "box", "ids"))
        if len(value) != 1:
            self.fail(key, "exactly one of nearest / box / ids", value)
        kind, v = next(iter(value.items()))
        if kind == "nearest":
            self.vector(v, f"{key}.nearest", dim)
        elif kind == "box":
            if not isinstance(v, list) or (dim and len(v) != dim) or not all(
                    isinstance(b, list) and len(b) == 2 for b in v):
                self.fail(f"{key}.box", f"[[lo, hi]] for each of the {dim or 2-3} axes", v)
            for d, b in enumerate(v):
                self.vector(b, f"{key}.box[{d}]", 2, allow_none=True)
        else:
            if not isinstance(v, list) or not v or not all(
                    isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= MAX_PARTICLES
                    for i in v):
                self.fail(f"{key}.ids", "a non-empty list of 1-based particle ids", v)
        return dict(value)



    def read(self, data, section, name, prefix, **narrower):
        """The value of key `name` of a mapping of `section` (at dotted place `prefix`), checked
        against its declaration; `narrower` overrides the declaration where the rest of the
        case decides (a default, a bound)."""
        spec = replace(section[name], **narrower)
        default = REQUIRED if spec.required and "default" not in narrower else spec.default
        if spec.kind in ("number", "integer"):
            return self.number(data, name, prefix, default, lo=spec.lo, hi=spec.hi,
                               integer=spec.kind == "integer", positive=spec.positive,
                               allow_none=spec.nullable)
        if spec.kind == "choice":
            return self.choice(data, name, prefix, spec.choices, default)
        if spec.kind == "flag":
            return self.flag(data, name, prefix, default)
        full = f"{prefix}.{name}" if prefix else name
        if spec.kind == "label":
            return self.label(data[name], full)
        raise TypeError(f"{full}: a {spec.kind} key is read by its section's code")

    def read_all(self, data, section, prefix, names):
        """{name: value} of the keys `names` of a mapping of `section`."""
        return {name: self.read(data, section, name, prefix) for name in names}
