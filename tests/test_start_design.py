"""A start design read from another run's dump (design.initial.file): reading, fitting onto
other particles, errors that name the key, and coarse-to-fine optimisation."""
import gzip
import shutil

import numpy as np
import pytest
import yaml

from deto_engines.inputs.case import load_case, parse_case
from deto_engines.common.errors import CaseError
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.outputs.output import write_dump
from deto_engines.inputs.start_design import read_dump_design
from deto_backends.reference import ReferenceEngine

from deto_engines.testing import beam_dict


def optimise(data, max_iterations=200):
    model = Model.from_case(parse_case(data))
    with ReferenceEngine() as eng:
        eng.setup(model)
        return model, Optimiser(model, eng, parse_case(data).optimiser).run(max_iterations)


def dumped(tmp_path, model, chi, name="design.lammpstrj"):
    path = tmp_path / name
    write_dump(path, model, chi, None)
    return path


def test_a_dump_is_read_back_plain_and_gzipped(tmp_path):
    model = Model.from_case(parse_case(beam_dict(nelx=12, nely=5)))
    chi = np.random.default_rng(1).uniform(model.chi_min, 1.0, model.n)
    path = dumped(tmp_path, model, chi)
    with open(path, "rb") as src, gzip.open(tmp_path / "design.lammpstrj.gz", "wb") as dst:
        shutil.copyfileobj(src, dst)
    for p in (path, tmp_path / "design.lammpstrj.gz"):
        pos, got = read_dump_design(p)
        assert np.allclose(pos[:, :2], model.positions) and np.allclose(got, chi, rtol=1e-9)


def test_the_same_lattice_starts_from_the_dumped_design(tmp_path):
    data = beam_dict(nelx=12, nely=5)
    model = Model.from_case(parse_case(data))
    chi = np.random.default_rng(2).uniform(model.chi_min, 1.0, model.n)
    path = dumped(tmp_path, model, chi)
    for fit in ("box", "none"):
        data["design"]["initial"] = {"file": str(path), "fit": fit}
        start = Model.from_case(parse_case(data)).initial_design()
        assert np.allclose(start, chi, rtol=1e-9)


def test_a_coarse_design_is_fitted_onto_a_finer_lattice_of_the_same_domain(tmp_path):
    """fit: box maps the coarse particles' span onto the fine one's: a left half solid, right
    half void coarse design gives the fine lattice the same halves."""
    coarse = Model.from_case(parse_case(beam_dict(nelx=10, nely=4, D=2e-3)))
    left = coarse.positions[:, 0] < 0.5 * coarse.positions[:, 0].max()
    path = dumped(tmp_path, coarse, np.where(left, 1.0, coarse.chi_min))
    data = beam_dict(nelx=20, nely=7, D=1e-3)
    data["design"]["initial"] = {"file": str(path)}
    fine = Model.from_case(parse_case(data))
    x = fine.positions[:, 0]
    start = fine.initial_design()
    assert np.all(start[x < 0.4 * x.max()] == 1.0)
    assert np.all(start[x > 0.6 * x.max()] == fine.chi_min)


@pytest.mark.parametrize("initial, key, says", [
    ({"file": "missing.lammpstrj"}, "design.initial.file", "an existing LAMMPS-style dump"),
    ({"file": "not_a_dump.txt"}, "design.initial.file", "ITEM: ATOMS"),
    ({"file": "design.lammpstrj", "fit": "stretch"}, "design.initial.fit", "box"),
    ({"fit": "box"}, "design.initial.file", "required"),
])
def test_bad_start_designs_name_the_key(tmp_path, initial, key, says):
    model = Model.from_case(parse_case(beam_dict(nelx=12, nely=5)))
    dumped(tmp_path, model, np.full(model.n, 0.5))
    (tmp_path / "not_a_dump.txt").write_text("x y chi\n1 2 3\n")
    data = beam_dict(nelx=12, nely=5)
    data["design"]["initial"] = initial
    path = tmp_path / "case.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(CaseError) as e:
        Model.from_case(load_case(path))
    assert key in str(e.value) and says in str(e.value) and str(path) in str(e.value)


def test_a_fine_optimisation_started_from_the_coarse_optimum_converges_sooner(tmp_path):
    """The same simply supported beam at two resolutions (D 2 mm and 1 mm, filter 1.5 D):
    started from the coarse optimum the fine run stops in fewer iterations than from the
    uniform start (27 against 53, measured). It refines the coarse layout of members, a local
    optimum of its own: here 8 % above the uniform start's finer truss (on the 3D cantilever
    7.8 % below the uniform start after 150), so the objective is held to 10 %."""
    stop = {"max_iterations": 200, "stop": ["objective"], "window": 10,
            "objective_tolerance": 1e-3}
    coarse, result = optimise(beam_dict(nelx=30, nely=10, D=2e-3, filter={"radius": 3e-3},
                                        optimiser=stop))
    path = dumped(tmp_path, coarse, result.chi)
    data = beam_dict(nelx=60, nely=19, D=1e-3, optimiser=stop)
    _, from_rest = optimise(data)
    data["design"]["initial"] = {"file": str(path)}
    _, started = optimise(data)
    assert from_rest.converged and started.converged
    assert len(started.history) < len(from_rest.history)
    assert started.final_objective <= 1.10 * from_rest.final_objective


def test_a_checkpoint_resumes_in_another_checkout_and_knows_its_files_by_content(tmp_path):
    """The files a case reads are part of its problem by content, not by path: the case and
    its start design copied elsewhere resume; a changed start design does not."""
    from deto_engines.common.errors import DetoError
    first = tmp_path / "a"
    first.mkdir()
    model = Model.from_case(parse_case(beam_dict(nelx=12, nely=5)))
    dumped(first, model, np.random.default_rng(4).uniform(0.2, 1.0, model.n))
    data = beam_dict(nelx=12, nely=5)
    data["design"]["initial"] = {"file": "design.lammpstrj"}
    (first / "case.yaml").write_text(yaml.safe_dump(data))

    def run(folder, resume):
        case = load_case(folder / "case.yaml")
        model = Model.from_case(case)
        with ReferenceEngine() as eng:
            eng.setup(model)
            return Optimiser(model, eng, case.optimiser, folder / "ck.npz").run(
                max_iterations=3 if resume else 2, resume=resume)
    run(first, False)
    second = tmp_path / "b"
    shutil.copytree(first, second)
    assert len(run(second, True).history) == 4
    lines = (second / "design.lammpstrj").read_text().splitlines()
    lines[-1] = lines[-1].rsplit(" ", 1)[0] + " 0.5"       # the last particle's chi (last column)
    (second / "design.lammpstrj").write_text("\n".join(lines) + "\n")
    with pytest.raises(DetoError, match="design.initial_file"):
        run(second, True)
