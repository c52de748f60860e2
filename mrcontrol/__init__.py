"""mrcontrol: the magnetic-microrobot loop of the TDC + TSM thesis as python-control IO blocks.

The public API, grouped by block family. Every block factory returns a ``control.NonlinearIOSystem``
with named signals; :func:`build_loop` wires them into Fig. 3-1 with ``control.interconnect``.
"""

from importlib.metadata import PackageNotFoundError, version as _version

# Errors
from .errors import AlgebraicLoopError, MrcontrolError, ParameterError, ScenarioFileError, UnknownKeyError

# Kernels: one copy of each block's math, wrapped as python-control blocks
from .blocks.kernel import Kernel, io_block, section_from_params, section_params, stack_members, vector_labels

# Physics and parameters
from .blocks.physics import (
    GRAVITY, Bead, Blood, apparent_weight, bead_mass, bead_volume, drag_force, magnetic_force,
    reynolds_number,
)

# Sources: trajectory, blood flow, disturbance
from .blocks.trajectory import (
    TRAJECTORY_PRESETS, Segment, Trajectory, evaluate_trajectory, quintic_coefficients,
    trajectory_kernel, trajectory_preset, trajectory_source,
)
from .blocks.environment import (
    Disturbance, FlowProfile, disturbance_force, disturbance_kernel, disturbance_source, flow_kernel,
    flow_source, flow_speed,
)

# Plant
from .blocks.plant import (
    DEFAULT_SUBSTEPS, PlantConstants, PlantParameters, continuous_plant, plant_acceleration, plant_constants,
    plant_kernel, plant_parameters, rk4_hold_step, sampled_plant,
)

# Controller, actuator, sensor
from .blocks.controller import (
    CONTROLLER_STATES, ESTIMATION_MODES, ControlGains, Controller, control_gains, controller_block,
    controller_estimates, controller_initial_state, controller_kernel, controller_law,
)
from .blocks.actuator import Actuator, saturate, saturation_block, saturation_kernel
from .blocks.sensor import (
    Sensor, noise_kernel, noise_source, noise_table, sensor_block, sensor_kernel, sensor_noise_kernel,
    sensor_noise_source,
)

# Filters and estimators
from .blocks.filters import (
    PLACEMENTS, Filter, filtered_derivative, kalman_block, kalman_design, kalman_initial_state, kalman_kernel,
    kalman_noise, kalman_step, lowpass_alpha, lowpass_block, lowpass_kernel, measurement_variance,
)

from .blocks.observer import observer_block, observer_initial_state, observer_kernel, observer_step

# Vessel geometry
from .vessel import Vessel, centreline_distance, path_direction, vessel_geometry, wall_clearance

# Scenario, loop, metrics
from .scenario import AXES, Scenario, Simulation, load_scenario, scenario_from_dict
from .scenario_toml import default_scenario_toml, scenario_toml
from .diagram import LOOP_OUTPUTS, build_blocks, build_loop, error_block, initial_state, scenario_params
from .compose import insert_block, replace_block
from .scheduling import OrderedLoop, ordered

# Drawing a diagram: the connection listing, DOT, Mermaid and a picture of any interconnection.
# (``mrcontrol.diagram`` is the function; the module that builds Fig. 3-1 stays importable as
# ``from mrcontrol.diagram import build_loop``.)
from .drawing import Connection, Connections, Diagram, connections, diagram, diagram_dot, diagram_mermaid, draw_diagram
from .simulation import ENGINES, SimulationResult, signal, simulate
from .batch import BatchResult, batch_response, check_params, loop_response, plan, run_kernels, simulate_batch
from .studies.sweep import SweepTable, sweep

# Named gain sets and scenarios (the thesis's, the noise case, the tuned sets): mrcontrol.presets
from . import presets
from .metrics import DIVERGENCE_LIMIT, METRIC_KEYS, WALL_LIMIT, compute_metrics, finite_prefix, tracking_error

try:
    __version__ = _version("mrcontrol")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = [
    # errors
    "AlgebraicLoopError", "MrcontrolError", "ParameterError", "ScenarioFileError", "UnknownKeyError",
    # kernels
    "Kernel", "io_block", "section_from_params", "section_params", "stack_members", "vector_labels",
    # physics
    "GRAVITY", "Bead", "Blood", "apparent_weight", "bead_mass", "bead_volume", "drag_force",
    "magnetic_force", "reynolds_number",
    # sources
    "TRAJECTORY_PRESETS", "Segment", "Trajectory", "evaluate_trajectory", "quintic_coefficients",
    "trajectory_kernel", "trajectory_preset", "trajectory_source",
    "Disturbance", "FlowProfile", "disturbance_force", "disturbance_kernel", "disturbance_source",
    "flow_kernel", "flow_source", "flow_speed",
    # plant
    "DEFAULT_SUBSTEPS", "PlantConstants", "PlantParameters", "continuous_plant", "plant_acceleration",
    "plant_constants", "plant_kernel", "plant_parameters", "rk4_hold_step", "sampled_plant",
    # controller, actuator, sensor
    "CONTROLLER_STATES", "ESTIMATION_MODES", "ControlGains", "Controller", "control_gains",
    "controller_block", "controller_estimates", "controller_initial_state", "controller_kernel", "controller_law",
    "filtered_derivative",
    "Actuator", "saturate", "saturation_block", "saturation_kernel",
    "Sensor", "noise_kernel", "noise_source", "noise_table", "sensor_block", "sensor_kernel",
    "sensor_noise_kernel", "sensor_noise_source",
    # filters
    "PLACEMENTS", "Filter", "kalman_block", "kalman_design", "kalman_initial_state", "kalman_kernel",
    "kalman_noise", "kalman_step", "lowpass_alpha", "lowpass_block", "lowpass_kernel", "measurement_variance",
    "observer_block", "observer_initial_state", "observer_kernel", "observer_step",
    # vessel
    "Vessel", "centreline_distance", "path_direction", "vessel_geometry", "wall_clearance",
    # scenario, loop, metrics
    "AXES", "Scenario", "Simulation", "load_scenario", "scenario_from_dict", "scenario_toml",
    "default_scenario_toml",
    "LOOP_OUTPUTS", "SimulationResult", "build_blocks", "build_loop", "error_block",
    "initial_state", "scenario_params", "signal", "simulate", "ENGINES", "OrderedLoop", "ordered",
    # composing: blocks of one's own in the thesis diagram
    "insert_block", "replace_block",
    # drawing
    "Connection", "Connections", "Diagram", "connections", "diagram", "diagram_dot", "diagram_mermaid",
    "draw_diagram",
    # batched runner
    "BatchResult", "batch_response", "check_params", "loop_response", "plan", "run_kernels", "simulate_batch",
    "SweepTable", "sweep",
    "DIVERGENCE_LIMIT", "METRIC_KEYS", "WALL_LIMIT", "compute_metrics", "finite_prefix", "tracking_error",
    # named gain sets and scenarios
    "presets",
    "__version__",
]
