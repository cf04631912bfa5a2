"""Every built-in engine and the example plugin pass the conformance kit."""
import pytest

from deto_engines.testing import EngineConformance


class TestReferenceConformance(EngineConformance):
    engine_name = "reference"


class TestLammpsConformance(EngineConformance):
    engine_name = "lammps"


@pytest.mark.engine("linear")
class TestExamplePluginConformance(EngineConformance):
    engine_name = "linear"
    load = -1e-3     # a linear solver: compare where geometric nonlinearity is negligible
    trajectory_tip_limit = 1e-5


class TestYadeConformance(EngineConformance):
    engine_name = "yade"


class TestLiggghtsConformance(EngineConformance):
    engine_name = "liggghts"
