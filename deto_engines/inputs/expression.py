"""User formulas over a run's quantities, for `objective: expression`.

A formula is a Python arithmetic expression over names and a few numpy reductions, checked
when the case is read (unknown names and constructs fail there, not in the middle of a run)
and evaluated without builtins. Names: the run's quantities below, plus the engine quantities
a simulation declares (e.g. LAMMPS variables, already converted to the case's units).

static runs:  work (F.u), strain (U), compliance (F.u - U), max_displacement, displacement
dynamic runs: the energies over time (dynamics.py): kinetic, strain, contact, work, damped, total,
              fracture, broken, time, step, compliance (= work - strain); arrays per record,
              reduced by the simulation's statistic unless the formula reduces them itself
"""
import ast

import numpy as np

from ..common.errors import DetoError

FUNCTIONS = {"max": np.max, "min": np.min, "mean": np.mean, "sum": np.sum, "abs": np.abs,
             "sqrt": np.sqrt, "exp": np.exp, "log": np.log, "final": lambda a: np.asarray(a)[-1],
             "norm": np.linalg.norm}
STATIC_NAMES = ("work", "strain", "compliance", "max_displacement", "displacement")
DYNAMIC_NAMES = ("kinetic", "strain", "contact", "work", "damped", "total", "fracture", "broken",
                 "time", "step", "compliance", "max_displacement", "displacement")
_NODES = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Call, ast.Name, ast.Constant, ast.Load,
          ast.Subscript, ast.Slice, ast.operator, ast.unaryop)


MAX_LENGTH = 10_000      # characters of a formula
MAX_EXPONENT = 100       # |constant exponent| of a power: 9**9**9 would run for ever
MAX_DEPTH = 100          # nesting of a formula: deeper ones overflow Python's compiler


def _depth(tree):
    """How deeply the nodes of `tree` nest (counted without recursion)."""
    deepest, stack = 0, [(tree, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        stack += [(child, d + 1) for child in ast.iter_child_nodes(node)]
    return deepest


def check(formula, names):
    """None if `formula` is a valid expression over `names` and FUNCTIONS, else why not."""
    formula = str(formula)
    if len(formula) > MAX_LENGTH:
        return f"a formula of at most {MAX_LENGTH:,} characters ({len(formula):,} given)"
    try:
        tree = ast.parse(formula, mode="eval")
    except SyntaxError as e:
        return f"not a valid expression ({e.msg})"
    except (RecursionError, MemoryError):
        return "a formula nested too deeply to parse"
    if _depth(tree) > MAX_DEPTH:
        return f"a formula nested at most {MAX_DEPTH} levels deep"
    for node in ast.walk(tree):
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            e = node.right.operand if isinstance(node.right, ast.UnaryOp) else node.right
            if not (isinstance(e, ast.Constant) and isinstance(e.value, (int, float))
                    and abs(e.value) <= MAX_EXPONENT):
                return f"a power's exponent must be a number of magnitude <= {MAX_EXPONENT}"
        if not isinstance(node, _NODES):
            return f"'{type(node).__name__}' is not allowed in an objective expression"
        if isinstance(node, ast.Constant) and not isinstance(node.value, (int, float)):
            return f"constant {node.value!r} is not a number"
        if isinstance(node, ast.Call) and not (isinstance(node.func, ast.Name)
                                               and node.func.id in FUNCTIONS and not node.keywords):
            return f"only the functions {sorted(FUNCTIONS)} can be called"
        if isinstance(node, ast.Name) and node.id not in names and node.id not in FUNCTIONS:
            return f"unknown name '{node.id}' (known: {sorted(names)})"
    return None


def evaluate(formula, quantities):
    """The formula's value on a run's quantities; DetoError naming the formula if it fails."""
    code = compile(ast.parse(formula, mode="eval"), "<objective expression>", "eval")
    try:
        with np.errstate(all="raise"):
            return eval(code, {"__builtins__": {}}, {**FUNCTIONS, **quantities})
    except (ArithmeticError, IndexError, TypeError, ValueError, FloatingPointError) as e:
        raise DetoError(f"objective expression '{formula[:200]}' cannot be evaluated on this "
                        f"run: {type(e).__name__}: {e}") from None


def run_quantities(result):
    """The names a formula can use for one SimulationResult."""
    u = result.displacement
    q = {"displacement": u, "max_displacement": float(np.linalg.norm(u, axis=1).max())}
    if result.series is None:
        q.update(work=result.external_work, strain=result.strain_energy,
                 compliance=result.external_work - result.strain_energy)
    else:
        q.update({k: np.asarray(v, dtype=float) for k, v in result.series.items()})
        q["compliance"] = q["work"] - q["strain"]
    q.update(result.quantities or {})
    return q
