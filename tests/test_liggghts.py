"""The LIGGGHTS engine against the reference engine (real LIGGGHTS runs)."""

import numpy as np
import pytest

from deto_engines.inputs.case import parse_case
from deto_engines.common.errors import ConvergenceError, EngineError, EngineUnavailable
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_backends.liggghts import LiggghtsEngine
from deto_backends.reference import ReferenceEngine

from deto_engines.testing import optimisation_agreement, agree, beam_dict, evaluate, model_of, random_design, rel

pytestmark = pytest.mark.engine("liggghts")


@pytest.mark.parametrize("seed", [0, 1])
def test_random_design_2d_beam(seed):
    e_obj, e_sens, umax = agree(LiggghtsEngine(), beam_dict(nelx=30, nely=10, force=-10.0), seed)
    assert umax < 0.1 * 1e-3           # a random design with chi 0.05..1 is soft: u < D / 10
    assert e_obj < 1e-4 and e_sens < 1e-3


def test_pair_table_equals_per_bond_types():
    data = beam_dict(nelx=20, nely=6, force=-100.0)
    data["design"]["chi_map"] = {"levels": 11}
    m = model_of(data)
    chi = random_design(m, 4)
    _, (J_table, d_table, _) = evaluate(LiggghtsEngine(), m, chi)
    _, (J_ref, d_ref, _) = evaluate(ReferenceEngine(), m, chi)
    assert abs(J_table - J_ref) / J_ref < 1e-5 and rel(d_table, d_ref) < 1e-3


@pytest.mark.parametrize("options", [{}, {"static_solver": "minimize"}],
                         ids=["newton", "minimize-chi-floor"])
def test_void_design_with_chi_min_1e_3(options):
    """An optimised design with voids at chi_min = 1e-3 (stiffness contrast 1e12), with the
    Newton corrector and with LIGGGHTS's CG, which solves at the chi floor 0.02: the solid
    stays within 1e-3 of the reference; energies use the true stiffness."""
    data = beam_dict(nelx=30, nely=10, force=-100.0)
    data["optimiser"] = {"max_iterations": 30}
    case = parse_case(data)
    m = Model.from_case(case)
    with ReferenceEngine() as ref:
        ref.setup(m)
        chi = Optimiser(m, ref, case.optimiser).run().chi
    assert (chi < 2e-3).mean() > 0.15            # many particles at chi_min
    ev, (J, dJ, _) = evaluate(LiggghtsEngine(**options), m, chi)
    ev_r, (J_ref, dJ_ref, _) = evaluate(ReferenceEngine(), m, chi)
    assert abs(J - J_ref) / J_ref < 1e-4
    assert rel(dJ, dJ_ref) < 1e-3
    solid = chi > 0.5
    u, u_ref = ev.results["load"].displacement, ev_r.results["load"].displacement
    assert np.abs(u - u_ref)[solid].max() < 1e-3 * np.abs(u_ref).max()


def test_non_convergence_quotes_liggghts():
    m = model_of(beam_dict(nelx=20, nely=6, force=-100.0))
    with pytest.raises(ConvergenceError, match=r"\[liggghts\].*residual.*LIGGGHTS: Stopping "
                                               r"criterion = max iterations"):
        evaluate(LiggghtsEngine(static_solver="minimize", max_iterations=10, tries=1), m,
                 np.ones(m.n))


def test_timeout_and_missing_executable():
    m = model_of(beam_dict(nelx=20, nely=6, force=-100.0))
    with pytest.raises(EngineError, match=r"\[liggghts\].*LIGGGHTS ran past its 0 s limit"):
        evaluate(LiggghtsEngine(timeout=1e-3), m, random_design(m, 1))
    with pytest.raises(EngineUnavailable, match="not found"):
        evaluate(LiggghtsEngine(executable="/nonexistent/liggghts"), m, np.ones(m.n))


def test_liggghts_errors_are_quoted(tmp_path):
    m = model_of(beam_dict(nelx=10, nely=4, force=-100.0))
    eng = LiggghtsEngine(keep_directory=str(tmp_path), commands=["fix bad all nosuchfix"])
    eng.setup(m)
    with pytest.raises(EngineError, match=r"\[liggghts\] (simulation 'load'.*error|LIGGGHTS "
                                          r"exited).*\n(.|\n)*ERROR.*[Ii]nvalid fix style"):
        eng.evaluate(np.ones(m.n))
    eng.close()                          # the engine's files are copied to keep_directory
    assert (tmp_path / "model.data").is_file() and (tmp_path / "fixes.in").is_file()


def test_runs_keep_their_own_mpi_session_directory(tmp_path, monkeypatch):
    """Open MPI gives every isolated singleton the same session directory under TMPDIR; two
    engines at once raced on it (one run removing it while another created it). With that
    shared place blocked by a file, LIGGGHTS still starts: its session lies in the engine's
    folder."""
    import os
    import socket
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    (tmp_path / f"ompi.{socket.gethostname()}.{os.getuid()}").write_text("not a directory")
    m = model_of(beam_dict(nelx=10, nely=4, force=-100.0))
    _, (J, _, _) = evaluate(LiggghtsEngine(), m, np.ones(m.n))
    _, (J_ref, _, _) = evaluate(ReferenceEngine(), m, np.ones(m.n))
    assert abs(J - J_ref) / J_ref < 1e-6


@pytest.mark.slow
def test_full_optimisation_matches_reference():
    # chi_min = 1e-3: voids handled by the engine's chi floor
    same, dJ = optimisation_agreement("liggghts", 60, 20)
    assert same >= 0.95 and dJ < 0.02
