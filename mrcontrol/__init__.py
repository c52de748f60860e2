"""mrcontrol: the magnetic-microrobot loop of the TDC + TSM thesis as python-control IO blocks.

The public API, grouped by block family. Every block factory returns a ``control.NonlinearIOSystem``
with named signals; :func:`build_loop` wires them into Fig. 3-1 with ``control.interconnect``.
"""

import importlib as _importlib
import importlib.abc as _importlib_abc
import importlib.util as _importlib_util
import sys as _sys
import types as _types
import warnings as _warnings
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

# The public API, module by module in the order of Fig. 3-1, imported on first use (PEP 562): ``import
# mrcontrol`` does not import python-control, scipy or matplotlib until a name that needs them is read.
_PUBLIC = {
    # errors
    "errors": ("AlgebraicLoopError", "MrcontrolError", "ParameterError", "ScenarioFileError", "UnknownKeyError"),
    # kernels: one copy of each block's math, wrapped as python-control blocks
    "blocks.kernel": ("Kernel", "io_block", "section_from_params", "section_params", "stack_members",
                      "vector_labels"),
    # physics and parameters
    "blocks.physics": ("GRAVITY", "Bead", "Blood", "apparent_weight", "bead_mass", "bead_volume", "drag_force",
                       "magnetic_force", "reynolds_number"),
    # sources: trajectory, blood flow, disturbance
    "blocks.trajectory": ("TRAJECTORY_PRESETS", "Segment", "Trajectory", "evaluate_trajectory",
                          "quintic_coefficients", "trajectory_kernel", "trajectory_preset", "trajectory_source"),
    "blocks.environment": ("Disturbance", "FlowProfile", "disturbance_force", "disturbance_kernel",
                           "disturbance_source", "flow_kernel", "flow_source", "flow_speed"),
    # plant
    "blocks.plant": ("DEFAULT_SUBSTEPS", "PlantConstants", "PlantParameters", "continuous_plant",
                     "plant_acceleration", "plant_constants", "plant_kernel", "plant_parameters", "rk4_hold_step",
                     "sampled_plant"),
    # controller, actuator, sensor
    "blocks.controller": ("CONTROLLER_STATES", "ESTIMATION_MODES", "ControlGains", "Controller", "control_gains",
                          "controller_block", "controller_estimates", "controller_initial_state",
                          "controller_kernel", "controller_law"),
    "blocks.actuator": ("Actuator", "saturate", "saturation_block", "saturation_kernel"),
    "blocks.sensor": ("Sensor", "noise_kernel", "noise_source", "noise_table", "sensor_block", "sensor_kernel",
                      "sensor_noise_kernel", "sensor_noise_source"),
    # filters and estimators
    "placements": ("PLACEMENTS",),
    "blocks.filter_section": ("Filter",),
    "blocks.lowpass": ("filtered_derivative", "lowpass_alpha", "lowpass_block", "lowpass_kernel"),
    "blocks.kalman": ("kalman_block", "kalman_design", "kalman_initial_state", "kalman_kernel", "kalman_noise",
                      "kalman_step", "measurement_variance"),
    "blocks.observer": ("observer_block", "observer_initial_state", "observer_kernel", "observer_step"),
    # vessel geometry
    "vessel": ("Vessel", "centreline_distance", "path_direction", "vessel_geometry", "wall_clearance"),
    # scenario, loop, metrics
    "scenario": ("AXES", "Scenario", "Simulation", "load_scenario", "scenario_from_dict"),
    "toml_text": ("default_scenario_toml", "scenario_toml"),
    "closed_loop": ("LOOP_OUTPUTS", "build_blocks", "build_loop", "error_block", "initial_state", "scenario_params"),
    "compose": ("insert_block", "replace_block"),
    # a continuous block as a discrete one, its inputs held over each period
    "sampling": ("sampled",),
    # a user's nlsys blocks in the batched runner: declared to broadcast over members, or not
    "control_blocks": ("vectorized",),
    # the optional compiled engine (engine="compiled"): its fallback warning, a user's compilable helper
    "compiled": ("CompiledFallbackWarning", "jitable"),
    "scheduling": ("OrderedLoop", "ordered"),
    # drawing a diagram: the connection listing, DOT, Mermaid and a picture of any interconnection
    "drawing": ("Connection", "Connections", "Diagram", "connections", "diagram", "diagram_dot", "diagram_mermaid",
                "draw_diagram"),
    "single_run": ("ENGINES", "SimulationResult", "signal", "simulate"),
    # the batched runner
    "batch": ("BatchResult", "batch_response", "check_params", "loop_response", "plan", "run_kernels",
              "simulate_batch"),
    "studies.sweep": ("SweepTable", "sweep"),
    # linear analysis: control.linearize without the states a loop does not use
    "studies.linear_analysis": ("linearize",),
    "metrics": ("DIVERGENCE_LIMIT", "METRIC_KEYS", "WALL_LIMIT", "compute_metrics", "finite_prefix",
                "tracking_error"),
}
#: Public name → the module (relative to the package) that holds it.
_WHERE = {name: module for module, names in _PUBLIC.items() for name in names}
#: Submodules that are public names themselves: the named gain sets and scenarios (mrcontrol.presets).
_SUBMODULES = ("presets",)

try:
    __version__ = _version("mrcontrol")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

# Names of earlier releases, kept importable with a DeprecationWarning naming their replacement
# (tests/test_public_names.py checks every public name of every release against git history).

_BUILD_KERNELS_MOVED = (
    "mrcontrol.build_kernels is deprecated: the kernels now read their parameter values at run time. "
    "Build the loop with mrcontrol.build_loop(scenario) (each block's kernel is sys.kernel, its parameters "
    "loop.params, a scenario's values mrcontrol.scenario_params(scenario, loop.params)) and run members "
    "with mrcontrol.simulate_batch or mrcontrol.batch_response")


def _bound_kernel(kernel, members, name):
    # A kernel with the members' prepared parameter values stacked and bound in: output(t, x, u) and
    # update(t, x, u), as the first releases' kernels took them (a p passed by the runner is ignored).
    from .blocks.kernel import Kernel, stack_members

    p = stack_members([kernel.prepared(values) for values in members], f"parameters of block {name!r}")

    def output(t, x, u, _p=None):
        return kernel.output(t, x, u, p)

    def update(t, x, u, _p=None):
        return kernel.update(t, x, u, p)

    return Kernel(kernel.inputs, kernel.outputs, kernel.states, output,
                  None if kernel.update is None else update, kernel.direct)


def _build_kernels(scenarios):
    """Deprecated: the kernels of Fig. 3-1 for one scenario or a batch of structurally equal scenarios.

    Use :func:`build_loop` (each block's ``sys.kernel``, the loop's ``params``) with
    :func:`simulate_batch` or :func:`batch_response` instead.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        Members may differ in parameter values, not in structure.

    Returns
    -------
    dict
        Block name → :class:`Kernel` whose ``output(t, x, u)`` and ``update(t, x, u)`` read the members'
        parameter values stacked along the last axis; ``plan(loop, kernels)`` runs them.

    Raises
    ------
    ParameterError
        If ``scenarios`` is not a Scenario or a non-empty list of structurally equal ones.
    """
    from .batch import check_scenarios
    from .closed_loop import build_loop, scenario_params

    members = check_scenarios(scenarios)
    loop = build_loop(members[0])
    values = [scenario_params(s, loop.params) for s in members]
    return {sys.name: _bound_kernel(sys.kernel, values, sys.name) for sys in loop.syslist}


#: Modules of earlier releases (mrcontrol.loop, mrcontrol.physics, ...) → where their names live now
#: (searched in order; "" is the package itself). ``mrcontrol.diagram``, ``mrcontrol.simulation`` and
#: ``mrcontrol.scenario_toml`` were renamed so that no module shares a public name (the function
#: ``mrcontrol.diagram``, the section ``mrcontrol.Simulation``, the function ``mrcontrol.scenario_toml``).
#: ``mrcontrol.sweep`` is not aliased: that name is the function now; its module's names are in
#: mrcontrol.studies.sweep.
_MOVED_MODULES = {
    "loop": ("closed_loop", "single_run", ""), "diagram": ("closed_loop", ""), "simulation": ("single_run",),
    "scenario_toml": ("toml_text",), "physics": ("blocks.physics",), "trajectory": ("blocks.trajectory",),
    "environment": ("blocks.environment",), "plant": ("blocks.plant",), "controller": ("blocks.controller",),
    "actuator": ("blocks.actuator",), "sensor": ("blocks.sensor",), "filters": ("blocks.filters",),
    "analysis": ("studies.linear_analysis",), "analyze": ("studies.analysis_report",),
    "compare": ("studies.filter_comparison",), "reproduce": ("studies.reproduce",),
    "sweeps": ("studies.sweep",), "tune": ("studies.tune",),
}


def _moved_message(old):
    new = ", ".join(f"mrcontrol.{t}" if t else "mrcontrol" for t in _MOVED_MODULES[old])
    return f"mrcontrol.{old} is deprecated: its names are in {new}; import them from there"


class _MovedModule(_types.ModuleType):
    """A module of an earlier release: its names read from the modules that hold them now."""

    def __getattr__(self, name):
        old = self.__name__.rpartition(".")[2]
        if not name.startswith("__"):
            for target in _MOVED_MODULES[old]:
                module = _importlib.import_module(f"{__name__}.{target}" if target else __name__)
                value = getattr(module, name, _MovedModule)         # one lookup: a deprecated name warns once
                if value is not _MovedModule:
                    return value
        raise AttributeError(f"module {self.__name__!r} has no attribute {name!r} ({_moved_message(old)})")


class _MovedModuleFinder(_importlib_abc.MetaPathFinder, _importlib_abc.Loader):
    """Finds the modules of :data:`_MOVED_MODULES` (after every real module: a file of that name wins)."""

    def find_spec(self, fullname, path=None, target=None):
        package, _, old = fullname.partition(".")
        if package != __name__ or old not in _MOVED_MODULES:
            return None
        return _importlib_util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        return _MovedModule(spec.name)

    def exec_module(self, module):
        _warnings.warn(_moved_message(module.__name__.rpartition(".")[2]), DeprecationWarning, stacklevel=2)


if not any(isinstance(f, _MovedModuleFinder) for f in _sys.meta_path):
    _sys.meta_path.append(_MovedModuleFinder())


def __getattr__(name):
    # A public name on first use (then kept in the module's namespace); a deprecated name with its warning.
    if name in _WHERE:
        value = getattr(_importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    elif name in _SUBMODULES:
        value = _importlib.import_module(f"{__name__}.{name}")
    elif name == "build_kernels":
        _warnings.warn(_BUILD_KERNELS_MOVED, DeprecationWarning, stacklevel=2)
        return _build_kernels
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


class _Package(_types.ModuleType):
    """The package's module: the import system sets a submodule as an attribute of its package when it is
    first imported, and the deprecated alias of an earlier release's module (``mrcontrol.diagram``, now
    :mod:`mrcontrol.closed_loop`) must not replace the public name it shares (the drawing function
    ``mrcontrol.diagram``); ``sys.modules`` still holds the alias."""

    def __setattr__(self, name, value):
        if name in _WHERE and isinstance(value, _types.ModuleType):
            return
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package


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
    # sampled-data blocks; python-control's own blocks in the batched runner
    "sampled", "vectorized",
    # the compiled engine
    "CompiledFallbackWarning", "jitable",
    # composing: blocks of one's own in the thesis diagram
    "insert_block", "replace_block",
    # drawing
    "Connection", "Connections", "Diagram", "connections", "diagram", "diagram_dot", "diagram_mermaid",
    "draw_diagram",
    # batched runner
    "BatchResult", "batch_response", "check_params", "loop_response", "plan", "run_kernels", "simulate_batch",
    "SweepTable", "sweep",
    # linear analysis
    "linearize",
    "DIVERGENCE_LIMIT", "METRIC_KEYS", "WALL_LIMIT", "compute_metrics", "finite_prefix", "tracking_error",
    # named gain sets and scenarios
    "presets",
    "__version__",
]
