"""YAML text of a case or study: numbers read as numbers, no key twice, bounded size."""
import re
from pathlib import Path

import yaml

from ...common.errors import CaseError
from ...common.trust import read_input


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads 1e8 / 1.0e-3 as floats (YAML 1.1 wants a sign and a dot) and
    refuses a mapping that gives a key twice (the last would win unseen)."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                line = seen.get(key)
                seen.setdefault(key, key_node.start_mark.line + 1)
            except TypeError:            # an unhashable key: SafeLoader says so
                continue
            if line is not None:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} given twice (lines {line} and "
                    f"{key_node.start_mark.line + 1})", key_node.start_mark)
        return super().construct_mapping(node, deep)


# numbers are decimal: YAML 1.1's base-60 (1:20 = 80) and octal (010 = 8) readings surprise
_INT, _FLOAT = "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"
_Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag not in (_INT, _FLOAT)]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver(_INT, re.compile(r"^[-+]?(?:0|[1-9][0-9_]*)$"),
                              list("-+0123456789"))
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)?$|^[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?$
               |^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$""", re.X),
    list("-+0123456789."))


MAX_YAML_NODES = 1_000_000     # values in a YAML document, aliases expanded


def read_yaml(path, what):
    """A case or study file's YAML (numbers like 1e-6 read as numbers), or a CaseError that
    says why not: not a regular file, too large, not UTF-8, not YAML, a key twice, nested too
    deeply, or aliases that expand beyond MAX_YAML_NODES values."""
    path = Path(path)
    data = read_input(path, path, "(file)", what)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise CaseError(path, "(file)", f"{what} in UTF-8", f"byte {e.start}: "
                        f"{e.object[e.start:e.start + 1]!r}") from None
    return load_yaml(text, path, "(file)", what)


def load_yaml(text, path, key, what):
    """YAML text (a file's, or a command-line value) as read_yaml reads it."""
    try:
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
            if node is not None and _expanded_size(node, {}, set()) > MAX_YAML_NODES:
                raise CaseError(path, key, f"{what} of at most {MAX_YAML_NODES:,} values "
                                "(aliases expanded)", "more, through aliases")
            return None if node is None else loader.construct_document(node)
        finally:
            loader.dispose()
    except yaml.YAMLError as e:
        raise CaseError(path, key, f"valid YAML ({what})", str(e).replace("\n", " ")) from None
    except RecursionError:
        raise CaseError(path, key, "YAML nested less deeply", "too deep to read") from None


def _expanded_size(node, sizes, open_):
    """Values in a YAML node graph with every alias expanded (billion laughs: 9 aliases of 9
    aliases ... in a few hundred bytes); a node that contains itself counts as too many."""
    if id(node) in sizes:
        return sizes[id(node)]
    if id(node) in open_:
        return MAX_YAML_NODES + 1
    open_.add(id(node))
    total = 1
    if isinstance(node, yaml.SequenceNode):
        total += sum(_expanded_size(v, sizes, open_) for v in node.value)
    elif isinstance(node, yaml.MappingNode):
        total += sum(_expanded_size(k, sizes, open_) + _expanded_size(v, sizes, open_)
                     for k, v in node.value)
    open_.discard(id(node))
    sizes[id(node)] = min(total, MAX_YAML_NODES + 1)
    return sizes[id(node)]


