"""The backend API: everything a DEM backend may use from deto-engines, and nothing else.

Built-in backends (engines/) and plugins import from this module only; what it names is kept
stable, the modules behind it may move. docs/adding-an-engine.md states how the pieces fit:

- the protocol: `Engine` (subclass it; declare `name`, `capabilities`, `default_options`),
  `Capabilities`, `SimulationResult`, `static_result`;
- DEM engines with a force model: `DemEngine` (the core's static solver drives the engine's
  forces to zero), `StaticState`, and the model's internal units (`InternalUnits`,
  `jacobi_masses`, `row_groups`);
- mechanics the core defines once: `internal_force`, `hertz_scale`, `POTENTIALS`,
  `tangential_damping_ratio`, `bonds_to_break`;
- dynamic runs: `initial_state`, `Trajectory`, `dynamic_result`;
- engines in other processes (started without mpirun's variables, tied to this process):
  `run_process`, `CommandWorker`, `JsonLineWorker`, `tail`;
- MPI: `self_communicator`, `group_communicator`, and for engines that span a
  --ranks-per-engine group `lead_group`, `send_to_group`, `receive_from_leader`;
- errors: `DetoError`, `EngineError`, `ConvergenceError`, `EngineUnavailable`,
  `UnsupportedCase`, `MechanismError`.
"""
from .protocol.dem import DemEngine, StaticState
from .protocol.dynamics import Trajectory, bonds_to_break, dynamic_result, initial_state
from .protocol.engine import Capabilities, Engine, SimulationResult, static_result
from .common.errors import ConvergenceError, DetoError, EngineError, EngineUnavailable, \
    MechanismError, UnsupportedCase
from .physics.granular import tangential_damping_ratio
from .physics.mechanics import hertz_scale, internal_force
from .parallel.mpi import group_communicator, lead_group, receive_from_leader, \
    self_communicator, send_to_group
from .physics.potentials import POTENTIALS
from .parallel.processes import CommandWorker, JsonLineWorker, run_process, tail
from .physics.scaling import InternalUnits, jacobi_masses, row_groups

__all__ = ["Capabilities", "CommandWorker", "ConvergenceError", "DemEngine", "DetoError",
           "Engine", "EngineError", "EngineUnavailable", "InternalUnits", "JsonLineWorker",
           "MechanismError", "POTENTIALS", "SimulationResult", "StaticState", "Trajectory",
           "UnsupportedCase", "bonds_to_break", "dynamic_result",
           "group_communicator", "hertz_scale", "initial_state", "internal_force",
           "jacobi_masses", "lead_group", "receive_from_leader", "row_groups",
           "run_process", "self_communicator", "send_to_group", "static_result",
           "tail", "tangential_damping_ratio"]
