"""Exceptions: every failure names what failed, what it said and how to fix it."""
import reprlib

_SHORT = reprlib.Repr()          # a value in a message: bounded, whatever the case file holds
_SHORT.maxstring = _SHORT.maxother = 200
_SHORT.maxlist = _SHORT.maxdict = _SHORT.maxtuple = 10
_SHORT.maxlevel = 3


class DetoError(Exception):
    """Base class of all deto-engines errors."""


class CaseError(DetoError):
    """A case file is malformed: names the file, the key and what was expected."""

    def __init__(self, path, key, expected, got=None):
        self.path, self.key, self.expected, self.got = path, key, expected, got
        where = f"{path}: " if path else ""
        msg = f"{where}key '{key}': expected {expected}"
        if got is not None:
            msg += f", got {_SHORT.repr(got)}"
        super().__init__(msg)

    def __reduce__(self):            # rebuilt from its parts in worker processes / MPI ranks
        return self.__class__, (self.path, self.key, self.expected, self.got)


class EngineUnavailable(DetoError):
    """The engine is not installed or cannot start."""


class UnsupportedCase(DetoError):
    """The case asks for something the engine does not declare."""


class EngineError(DetoError):
    """An engine crashed, timed out or returned something unusable."""

    def __init__(self, engine, message, hint=None):
        self.engine, self.message, self.hint = engine, message, hint
        text = f"[{engine}] {message}"
        if hint:
            text += f"\n  how to fix: {hint}"
        super().__init__(text)

    def __reduce__(self):
        return self.__class__, (self.engine, self.message, self.hint)


class ConvergenceError(EngineError):
    """A static solve did not reach equilibrium to the requested force residual."""


class MechanismError(EngineError):
    """The structure is a mechanism (singular stiffness, floating or unsupported parts)."""
