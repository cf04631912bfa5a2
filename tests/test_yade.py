"""The YADE engine against the reference engine (real YADE sessions)."""
import os
import signal

import numpy as np
import pytest

from deto_engines.common.errors import ConvergenceError, EngineError
from deto_backends.yade import YadeEngine

from deto_engines.testing import optimisation_agreement, agree, beam_dict, block_dict, model_of, random_design

pytestmark = pytest.mark.engine("yade")


@pytest.mark.parametrize("seed", [0, 1])
def test_random_design_2d_beam(seed):
    e_obj, e_sens, _ = agree(YadeEngine(), beam_dict(nelx=24, nely=8, force=-1.0), seed)
    assert e_obj < 1e-4 and e_sens < 1e-3


def test_random_design_3d_block():
    e_obj, e_sens, _ = agree(YadeEngine(), block_dict(force=-1.0))
    assert e_obj < 1e-4 and e_sens < 1e-3


def test_geometric_nonlinearity_and_imposed_displacement():
    """A large imposed displacement (0.5 % of the span): bonds follow rotations as in the
    reference engine."""
    data = beam_dict(nelx=20, nely=6)
    data["simulations"][0]["loads"] = [{"select": {"nearest": [0.01, 0.00433]},
                                        "displacement": [None, -1e-4]}]
    data["simulations"][0]["objective"] = "strain_energy"
    e_obj, e_sens, _ = agree(YadeEngine(force_tolerance=1e-8), data)
    assert e_obj < 1e-4 and e_sens < 1e-3


def test_warm_start_saves_steps_and_cache():
    m = model_of(beam_dict(nelx=20, nely=6, force=-1.0))
    chi = random_design(m, 5)
    with YadeEngine(static_solver="relaxation") as eng:
        eng.setup(m)
        first = eng.evaluate(chi)
        assert eng.evaluate(chi.copy()) is first
        second = eng.evaluate(np.clip(chi * 1.02, 0, 1))
    with YadeEngine(static_solver="relaxation", warm_start=False) as cold:
        cold.setup(m)
        third = cold.evaluate(np.clip(chi * 1.02, 0, 1))
    warm, cold = second.results["load"], third.results["load"]
    assert warm.info["steps"] < cold.info["steps"]
    assert np.allclose(warm.displacement, cold.displacement, rtol=0,
                       atol=1e-5 * np.abs(cold.displacement).max())


def test_non_convergence_is_an_error():
    m = model_of(beam_dict(nelx=20, nely=6, force=-1.0))
    with YadeEngine(static_solver="relaxation", max_steps=400) as eng:
        eng.setup(m)
        with pytest.raises(ConvergenceError, match=r"\[yade\].*max_steps after 400 steps"):
            eng.evaluate(np.ones(m.n))


def test_dead_session_is_a_clear_error():
    m = model_of(beam_dict(nelx=10, nely=4))
    with YadeEngine() as eng:
        eng.setup(m)
        os.kill(eng.worker.proc.pid, signal.SIGKILL)
        with pytest.raises(EngineError, match=r"\[yade\] the worker (died|has exited)"):
            eng.evaluate(np.ones(m.n))


def test_request_timeout_kills_the_session():
    m = model_of(beam_dict(nelx=20, nely=6, force=-1.0))
    with YadeEngine(static_solver="relaxation", request_timeout=0.1,
                     stall_steps=10**9) as eng:
        eng.setup(m)
        with pytest.raises(EngineError, match="no answer within"):
            eng.evaluate(random_design(m, 3))
        assert eng.worker.proc.poll() is not None


@pytest.mark.slow
def test_full_optimisation_matches_reference():
    same, dJ = optimisation_agreement("yade", 40, 12)
    assert same >= 0.95 and dJ < 0.02
