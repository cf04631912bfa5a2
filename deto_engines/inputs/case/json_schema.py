"""The JSON Schema of a case file, generated from schema.py's declarations, for editors (YAML
language servers complete keys, show each key's meaning and flag unknown keys and values out
of range as a case is typed). It checks what a key takes on its own; the rules that tie keys
together and the checks against particles and files are the reader's alone (`deto evaluate`
reports them all)."""
from .schema import CASE, SELECTION, VECTOR, Section
from .types import AXES

DRAFT = "https://json-schema.org/draft/2020-12/schema"
NUMBER = {"type": "number"}


def case_schema():
    """The whole schema: the case's top level, every section under $defs."""
    defs = {"selection": _selection()}
    root = _section(CASE, defs)
    return {"$schema": DRAFT, "title": "deto-engines case", "type": "object", **root,
            "$defs": dict(sorted(defs.items()))}


def _section(section, defs):
    """A section's keys; `type: object` is said where it is used, which may also allow null."""
    out = {"description": section.doc, "additionalProperties": False,
           "properties": {name: _key(k, defs) for name, k in section.keys.items()}}
    if section.required:
        out["required"] = list(section.required)
    return out


def _ref(section, defs):
    if section.name not in defs:
        defs[section.name] = _section(section, defs)
    return {"type": "object", "$ref": f"#/$defs/{section.name}"}


def _vector(key):
    item = {"type": ["number", "null"]} if key.free_items else NUMBER
    n = {"dim": (2, 3)}.get(key.length, (key.length, key.length))
    return {"type": "array", "items": item, "minItems": n[0], "maxItems": n[1]}


def _number(key):
    out = {"type": "integer" if key.kind == "integer" else "number"}
    if key.lo is not None:
        out["minimum"] = key.lo
    elif key.positive:
        out["exclusiveMinimum"] = 0
    if key.hi is not None:
        out["maximum"] = key.hi
    return out


def _value(key, defs):
    """The schema of a key's value, null aside."""
    if key.kind in ("number", "integer"):
        return _number(key)
    if key.kind in ("section", "list", "mapping"):
        inner = _ref(key.of, defs) if isinstance(key.of, Section) else _value(key.of, defs)
        return {"section": inner,
                "list": {"type": "array", "items": inner},
                "mapping": {"type": "object", "additionalProperties": inner,
                            "propertyNames": {"pattern": "^[A-Za-z_][A-Za-z0-9_]*$"}}}[key.kind]
    if key.kind == "vector":
        return _vector(key)
    if key.kind == "any":
        return _resolved(key.schema, defs)
    fixed = {"choice": {"enum": list(key.choices)}, "flag": {"type": "boolean"},
             "label": {"type": "string", "minLength": 1, "maxLength": 200},
             "text": {"type": "string"}, "path": {"type": "string", "minLength": 1},
             "selection": {"$ref": "#/$defs/selection"}, "box": _box(NUMBER),
             "axes": {"type": "array", "minItems": 1, "items": {"enum": list(AXES)}}}
    return dict(fixed[key.kind])


def _box(item):
    """[[lo, hi] per axis], 2 or 3 axes."""
    return {"type": "array", "minItems": 2, "maxItems": 3,
            "items": {"type": "array", "items": item, "minItems": 2, "maxItems": 2}}


def _resolved(schema, defs):
    """A hand-written schema with the Sections in it replaced by references to theirs."""
    if isinstance(schema, Section):
        return _ref(schema, defs)
    if isinstance(schema, dict):
        return {k: _resolved(v, defs) for k, v in schema.items()}
    if isinstance(schema, list):
        return [_resolved(v, defs) for v in schema]
    return schema


def _key(key, defs):
    out = _value(key, defs)
    if key.nullable and isinstance(out.get("type"), str):
        out["type"] = [out["type"], "null"]
    elif key.nullable:
        out = {"anyOf": [out, {"type": "null"}]}
    out["description"] = key.doc
    if key.default is not None and not isinstance(key.default, tuple):
        out["default"] = key.default
    return out


def _selection():
    """{nearest: point} | {box: [[lo, hi] per axis], null: unbounded} | {ids: [...]}."""
    box = _box({"type": ["number", "null"]})
    ids = {"type": "array", "minItems": 1, "items": {"type": "integer", "minimum": 1}}
    forms = {"nearest": _vector(VECTOR), "box": box, "ids": ids}
    return {"description": SELECTION.doc, "oneOf": [
        {"type": "object", "additionalProperties": False, "required": [k],
         "properties": {k: v}} for k, v in forms.items()]}
