"""The Fig. 3-1 closed loop: blocks wired by signal name with :func:`control.interconnect`.

::

    traj ─p_d,v_d,a_d─▶ ctrl ──u──▶ sat ──u_sat──▶ plant ──p──▶ sensor ──y──▶ ctrl
                         ▲            │              ▲  ▲          ▲
                         └── u_sat ───┘     flow.v_f ┘  └ dist.d   noise.n

The loop runs at the controller period L: ``ctrl`` and ``plant`` are discrete-time blocks with
``dt = L`` (the plant integrates each period with its inputs held); every other block is static with
``dt=None``. python-control refuses to connect a ``dt=0`` system to a ``dt>0`` one, which is why the
plant in the loop is :func:`~mrcontrol.plant.sampled_plant`.
"""

from typing import NamedTuple

import control
import numpy as np

from .actuator import saturation_block
from .controller import controller_block, controller_initial_state
from .environment import disturbance_source, flow_source
from .errors import ParameterError, UnknownKeyError
from .metrics import compute_metrics
from .plant import plant_constants, sampled_plant
from .scenario import Scenario
from .sensor import noise_source, noise_table, sensor_block
from .trajectory import trajectory_source

__all__ = ["LOOP_OUTPUTS", "SimulationResult", "build_blocks", "build_loop", "error_block", "initial_state", "signal", "simulate"]

#: Output signals of the closed loop, each a vector over the axes (``p[0]``, …).
LOOP_OUTPUTS = ("p", "v", "p_d", "e", "u", "u_sat", "y")


def error_block(n_axes, *, name="err"):
    """Summing junction ``e = p_d - p``: static, inputs ``p_d[i]``, ``p[i]``; outputs ``e[i]`` (m)."""
    def outfcn(t, x, u, params):
        u = np.asarray(u, dtype=float)
        return u[:n_axes] - u[n_axes:]

    return control.NonlinearIOSystem(
        None, outfcn, inputs=[f"{s}[{i}]" for s in ("p_d", "p") for i in range(n_axes)],
        outputs=[f"e[{i}]" for i in range(n_axes)], dt=None, name=name)


def build_blocks(scenario):
    """The blocks of Fig. 3-1 for ``scenario``, as a dict name → ``control.NonlinearIOSystem``.

    The noise table is drawn here from ``numpy.random.default_rng(scenario.simulation.seed)``.
    """
    sim = scenario.simulation
    n, L = scenario.n_axes, sim.sample_time
    rng = np.random.default_rng(sim.seed)
    consts = plant_constants(scenario.bead, scenario.blood, scenario.up)
    return {
        "traj": trajectory_source(scenario.trajectory, name="traj"),
        "flow": flow_source(scenario.flow, scenario.flow_direction, name="flow"),
        "dist": disturbance_source(scenario.disturbance, scenario.up, name="dist"),
        "noise": noise_source(noise_table(scenario.sensor, sim.n_steps + 1, n, rng), L, name="noise"),
        "sensor": sensor_block(n, name="sensor"),
        "ctrl": controller_block(scenario.controller, n, L, name="ctrl"),
        "sat": saturation_block(scenario.actuator, n, name="sat"),
        "plant": sampled_plant(consts, n, L, n_substeps=sim.substeps, name="plant"),
        "err": error_block(n, name="err"),
    }


_CONNECTIONS = [
    ["sensor.p", "plant.p"],
    ["sensor.n", "noise.n"],
    ["ctrl.y", "sensor.y"],
    ["ctrl.p_d", "traj.p_d"],
    ["ctrl.v_d", "traj.v_d"],
    ["ctrl.a_d", "traj.a_d"],
    ["ctrl.u_sat", "sat.u_sat"],
    ["sat.u", "ctrl.u"],
    ["plant.u", "sat.u_sat"],
    ["plant.v_f", "flow.v_f"],
    ["plant.d", "dist.d"],
    ["err.p_d", "traj.p_d"],
    ["err.p", "plant.p"],
]

_OUTPUT_SOURCES = {"p": "plant.p", "v": "plant.v", "p_d": "traj.p_d", "e": "err.e",
                   "u": "ctrl.u", "u_sat": "sat.u_sat", "y": "sensor.y"}


def build_loop(scenario=None, **kwargs):
    """Assemble Fig. 3-1 for a scenario with :func:`control.interconnect`.

    Parameters
    ----------
    scenario : Scenario, optional
        Default: ``Scenario()``, the thesis's Fig. 3-5b run.
    **kwargs
        None are accepted; an unknown keyword raises :class:`~mrcontrol.errors.UnknownKeyError`.

    Returns
    -------
    control.InterconnectedSystem
        Discrete-time (``dt = L``), no inputs, named ``"loop"``. Outputs ``p[i]``, ``v[i]``, ``p_d[i]``,
        ``e[i]``, ``u[i]``, ``u_sat[i]``, ``y[i]`` for each axis i (SI units). Its subsystems are
        ``traj``, ``flow``, ``dist``, ``noise``, ``sensor``, ``ctrl``, ``sat``, ``plant`` and ``err``.
    """
    if kwargs:
        raise UnknownKeyError(f"build_loop() got unknown keyword(s): {', '.join(sorted(kwargs))}")
    scenario = Scenario() if scenario is None else scenario
    n = scenario.n_axes
    blocks = build_blocks(scenario)
    outputs = [f"{s}[{i}]" for s in LOOP_OUTPUTS for i in range(n)]
    return control.interconnect(
        list(blocks.values()), connections=_CONNECTIONS, inplist=[],
        outlist=[_OUTPUT_SOURCES[s] for s in LOOP_OUTPUTS], outputs=outputs, name="loop")


def initial_state(scenario, loop):
    """The loop's initial state: at rest at the trajectory's start (shape (loop.nstates,)).

    The plant is at ``trajectory.start`` with zero velocity; the controller's delayed measurements equal
    the start and its previous commands and integral are 0 (so the bead first sinks under its weight).
    """
    p0 = np.asarray(scenario.trajectory.start, dtype=float)
    parts = {"ctrl": controller_initial_state(p0), "plant": np.concatenate([p0, np.zeros_like(p0)])}
    unknown = [sys.name for sys in loop.syslist if sys.nstates and sys.name not in parts]
    if unknown:
        raise ParameterError(f"initial_state: no initial state known for subsystem(s) {', '.join(unknown)}; "
                             "name the controller 'ctrl' and the plant 'plant'")
    return np.concatenate([parts[sys.name] for sys in loop.syslist if sys.nstates])


class SimulationResult(NamedTuple):
    """What :func:`simulate` returns; unpacks as ``response, metrics, scenario``."""

    response: control.TimeResponseData  #: python-control's response; outputs named as :data:`LOOP_OUTPUTS`
    metrics: dict                       #: see :func:`mrcontrol.metrics.compute_metrics`
    scenario: Scenario


def signal(response, name):
    """The rows of a vector output ``name`` of a loop response, shape (n_axes, n_t)."""
    labels = list(response.output_labels)
    rows = [i for i, lab in enumerate(labels) if lab.startswith(name + "[")]
    if not rows:
        bases = sorted({lab.split("[")[0] for lab in labels})
        raise UnknownKeyError(f"signal {name!r}: not an output of the response; outputs are {', '.join(bases)}")
    return np.asarray(response.outputs)[rows]


def simulate(scenario=None, **kwargs):
    """Run the closed loop with :func:`control.input_output_response` and compute its metrics.

    A diverging run is reported through ``metrics["diverged"]``, never raised.

    Parameters
    ----------
    scenario : Scenario, optional
        Default ``Scenario()``.

    Returns
    -------
    SimulationResult
    """
    if kwargs:
        raise UnknownKeyError(f"simulate() got unknown keyword(s): {', '.join(sorted(kwargs))}")
    scenario = Scenario() if scenario is None else scenario
    loop = build_loop(scenario)
    t = scenario.simulation.times
    with np.errstate(all="ignore"):
        resp = control.input_output_response(loop, t, 0, initial_state(scenario, loop))
        u_max = scenario.actuator.u_max
        metrics = compute_metrics(resp.time, signal(resp, "p_d"), signal(resp, "p"),
                                  signal(resp, "u_sat"), scenario.trajectory.boundaries, u_max,
                                  norm_limit=scenario.actuator.limit == "norm")
    return SimulationResult(resp, metrics, scenario)
