"""mrcontrol: the magnetic-microrobot loop of the TDC + TSM thesis as python-control IO blocks.

The public API, grouped by block family. Every block factory returns a ``control.NonlinearIOSystem``
with named signals; :func:`build_loop` wires them into Fig. 3-1 with ``control.interconnect``.
"""

from importlib.metadata import PackageNotFoundError, version as _version

# Errors
from .errors import MrcontrolError, ParameterError, ScenarioFileError, UnknownKeyError

# Physics and parameters
from .physics import (
    GRAVITY, Bead, Blood, apparent_weight, bead_mass, bead_volume, drag_force, magnetic_force,
    reynolds_number,
)

# Sources: trajectory, blood flow, disturbance
from .trajectory import (
    TRAJECTORY_PRESETS, Segment, Trajectory, evaluate_trajectory, quintic_coefficients,
    trajectory_preset, trajectory_source,
)
from .environment import (
    Disturbance, FlowProfile, disturbance_force, disturbance_source, flow_source, flow_speed,
)

# Plant
from .plant import (
    DEFAULT_SUBSTEPS, PlantConstants, continuous_plant, plant_acceleration, plant_constants,
    rk4_hold_step, sampled_plant,
)

# Controller, actuator, sensor
from .controller import (
    CONTROLLER_STATES, ControlGains, Controller, control_gains, controller_block,
    controller_initial_state, controller_law,
)
from .actuator import Actuator, saturate, saturation_block
from .sensor import Sensor, noise_source, noise_table, sensor_block

# Scenario, loop, metrics
from .scenario import AXES, Scenario, Simulation, load_scenario, scenario_from_dict
from .loop import (
    LOOP_OUTPUTS, SimulationResult, build_blocks, build_loop, error_block, initial_state, signal,
    simulate,
)
from .metrics import DIVERGENCE_LIMIT, METRIC_KEYS, WALL_LIMIT, compute_metrics, tracking_error

try:
    __version__ = _version("mrcontrol")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = [
    # errors
    "MrcontrolError", "ParameterError", "ScenarioFileError", "UnknownKeyError",
    # physics
    "GRAVITY", "Bead", "Blood", "apparent_weight", "bead_mass", "bead_volume", "drag_force",
    "magnetic_force", "reynolds_number",
    # sources
    "TRAJECTORY_PRESETS", "Segment", "Trajectory", "evaluate_trajectory", "quintic_coefficients",
    "trajectory_preset", "trajectory_source",
    "Disturbance", "FlowProfile", "disturbance_force", "disturbance_source", "flow_source", "flow_speed",
    # plant
    "DEFAULT_SUBSTEPS", "PlantConstants", "continuous_plant", "plant_acceleration", "plant_constants",
    "rk4_hold_step", "sampled_plant",
    # controller, actuator, sensor
    "CONTROLLER_STATES", "ControlGains", "Controller", "control_gains", "controller_block",
    "controller_initial_state", "controller_law",
    "Actuator", "saturate", "saturation_block",
    "Sensor", "noise_source", "noise_table", "sensor_block",
    # scenario, loop, metrics
    "AXES", "Scenario", "Simulation", "load_scenario", "scenario_from_dict",
    "LOOP_OUTPUTS", "SimulationResult", "build_blocks", "build_loop", "error_block", "initial_state",
    "signal", "simulate",
    "DIVERGENCE_LIMIT", "METRIC_KEYS", "WALL_LIMIT", "compute_metrics", "tracking_error",
    "__version__",
]
