"""What every test file shares: the `engine` marker and the fuzz summary. Case builders and
comparison helpers live in deto_engines.testing (the conformance kit), importable in any
pytest import mode.

    @pytest.mark.engine("lammps")            # skipped where LAMMPS is missing, with why
    pytest.param("yade", marks=pytest.mark.engine("yade"))     # one parameter of a test

With CI=true (the README's test command under CI) a missing engine fails the test instead:
CI runs everything."""
import collections
import functools
import os
import sys

import pytest


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: whole optimisations, studies and compares")
    config.addinivalue_line("markers", "engine(*names): needs these engines (skipped where "
                                       "one is missing; a failure under CI=true)")


@functools.cache
def missing_engine(name):
    """Why engine `name` cannot run here, or '' when it can."""
    from deto_engines.protocol.registry import engine_class
    from deto_engines.common.errors import EngineUnavailable
    try:
        ok, _, reason = engine_class(name).availability()
    except EngineUnavailable as e:
        return str(e)
    return "" if ok else f"engine '{name}' is not available here: {reason}"


def pytest_runtest_setup(item):
    for mark in item.iter_markers("engine"):
        for name in mark.args:
            why = missing_engine(name)
            if why and os.environ.get("CI") == "true":
                pytest.fail(f"{why} (CI runs every engine: the README's test command "
                            "installs them)", pytrace=False)
            if why:
                pytest.skip(why)


FUZZ_TRIED = collections.Counter()    # from every process that ran fuzz tests (pytest -n N)


def _fuzz_tried():
    """This process's counts of generated inputs (tests/test_fuzz_cases.py)."""
    fuzz = next((m for k, m in sys.modules.items() if k.endswith("test_fuzz_cases")), None)
    return dict(fuzz.TRIED) if fuzz is not None else {}


def pytest_sessionfinish(session):
    if hasattr(session.config, "workeroutput"):          # a pytest-xdist worker: to the main
        session.config.workeroutput["fuzz_tried"] = _fuzz_tried()


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    FUZZ_TRIED.update(getattr(node, "workeroutput", {}).get("fuzz_tried", {}))


def pytest_terminal_summary(terminalreporter):
    """How many generated inputs the fuzz suite tried."""
    tried = FUZZ_TRIED + collections.Counter(_fuzz_tried())
    if tried:
        terminalreporter.write_line("fuzz inputs tried (each ended cleanly or failed a test): "
                                    + ", ".join(f"{k} {v}" for k, v in sorted(tried.items())))
