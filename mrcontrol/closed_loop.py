"""The Fig. 3-1 closed loop: blocks wired by signal name with :func:`control.interconnect`.

Its picture, ``docs/fig-3-1.svg``, is drawn from the live interconnection by :mod:`mrcontrol.drawing`
(``mrcontrol diagram`` for any scenario): ``traj`` feeds ``ctrl``; ``ctrl → [ufilt] → sat → plant →
sensor → [yfilt | kf] → ctrl``, with ``flow``, ``dist`` and ``noise`` entering the plant and the sensor, and
``u_sat`` and the command as sent on (``u_cmd``) fed back to ``ctrl``.

The loop runs at the controller period L: ``ctrl``, ``plant`` and the filters are discrete-time blocks
with ``dt = L`` (the plant integrates each period with its inputs held); every other block is static
with ``dt=None``. python-control refuses to connect a ``dt=0`` system to a ``dt>0`` one, which is why
the plant in the loop is :func:`~mrcontrol.blocks.plant.sampled_plant`.

Each block declares its parameters through python-control's ``params`` under the scenario's dotted keys
(``controller.Gbar``, ``blood.viscosity``, ``filter.time_constant``, …), with the scenario's values as
defaults, so ``loop.params`` lists them all and ``params={...}`` given to ``control.input_output_response``,
``control.linearize`` or ``control.find_operating_point`` changes them without rebuilding the loop.
Structure (axes, sample time, run length, trajectory, filter placement, the form of the acceleration
estimate and of the limit, the vessel's orientation) is not a parameter: it shapes the diagram.
:func:`scenario_params` reads a scenario's values for those names; the batched runner of
:mod:`mrcontrol.batch` steps the same kernels over many members, each with its own values.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

import control
import numpy as np

from .blocks.actuator import saturation_block
from .blocks.controller import controller_block, controller_initial_state
from .blocks.environment import disturbance_force, disturbance_source, flow_source
from .blocks.error import error_block, error_kernel
from .blocks.kalman import KALMAN_NAME, kalman_block, kalman_design, kalman_initial_state, measurement_variance
from .blocks.lowpass import lowpass_block
from .blocks.observer import OBSERVER_NAME, OBSERVER_OUTPUTS, observer_block, observer_initial_state
from .blocks.plant import plant_acceleration, plant_constants, plant_parameters, sampled_plant
from .blocks.sensor import sensor_block, sensor_noise_source
from .blocks.trajectory import trajectory_source
from .errors import ParameterError, UnknownKeyError
from .placements import PLACEMENT_ESTIMATES
from .scenario import Scenario
from .scheduling import ordered

if TYPE_CHECKING:
    from filterpy.kalman import KalmanFilter
    from numpy.typing import ArrayLike

    from .scheduling import OrderedLoop

__all__ = ["LOOP_OUTPUTS", "KALMAN_OUTPUTS", "ESTIMATORS", "rest_acceleration", "build_blocks", "build_loop",
           "error_block", "error_kernel", "initial_state", "loop_connections", "loop_outputs",
           "scenario_kalman_design", "scenario_params"]

#: Output signals of the closed loop, each a vector over the axes (``p[0]``, …).
LOOP_OUTPUTS = ("p", "v", "p_d", "e", "u", "u_sat", "y")
#: Extra outputs of a loop with the Kalman estimator: its position, velocity and acceleration estimates.
KALMAN_OUTPUTS = ("p_hat", "v_hat", "a_hat")
#: The estimator placements: block name and the loop outputs it adds.
ESTIMATORS = {"kalman": (KALMAN_NAME, KALMAN_OUTPUTS), "observer": (OBSERVER_NAME, OBSERVER_OUTPUTS)}


def _scenario(scenario, where):
    # the scenario argument of a public function, or refused naming the function
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"{where}(scenario={_short(scenario)}): must be a Scenario (read a TOML file "
                             "with mrcontrol.load_scenario first)")
    return scenario


def _short(value):
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def scenario_params(scenario: Scenario, names: Iterable[str]) -> dict[str, Any]:
    """The values a scenario gives to the named loop parameters (the dotted keys of its TOML file).

    Parameters
    ----------
    scenario : Scenario
    names : iterable of str
        Parameter names, e.g. ``loop.params`` of :func:`build_loop`.

    Returns
    -------
    dict
        Name → value, as :meth:`Scenario.value` reads it (None for an optional value left unset).

    Raises
    ------
    UnknownKeyError
        For a name that is not a key of the scenario.

    Examples
    --------
    >>> scenario_params(Scenario(), ["controller.Gbar", "blood.flow.mean", "actuator.u_max"])
    {'controller.Gbar': 0.001, 'blood.flow.mean': 0.045, 'actuator.u_max': None}
    """
    _scenario(scenario, "scenario_params")
    if isinstance(names, (str, bytes)) or not hasattr(names, "__iter__"):
        raise ParameterError(f"scenario_params(names={_short(names)}): must be a list of parameter names, "
                             "e.g. loop.params")
    names = tuple(names)
    for name in names:
        if not isinstance(name, str):
            raise ParameterError(f"scenario_params: parameter name {name!r} must be a str, e.g. 'controller.Gbar'")
    return {name: getattr(section(scenario), field) for name, (section, field) in _fields(names).items()}


@functools.lru_cache(maxsize=64)
def _fields(names):
    # name -> (the scenario's section getter, the field), checked once per tuple of names
    default, out = Scenario(), {}
    for name in names:
        section, _, field = str(name).rpartition(".")
        get = _flow_section if section == "blood.flow" else operator.attrgetter(section)
        try:
            obj = get(default) if section else None
        except AttributeError:
            obj = None
        if obj is None or field not in getattr(type(obj), "__dataclass_fields__", {}):
            raise UnknownKeyError(f"parameter {name!r}: not a key of the scenario")
        out[name] = (get, field)
    return out


def _flow_section(scenario):
    return scenario.flow


def scenario_kalman_design(scenario: Scenario) -> KalmanFilter:
    """The Kalman design of a scenario's estimator: the one ``kf`` and ``obs`` start from (``P``: its P_0).

    :func:`~mrcontrol.blocks.kalman.kalman_design` for the scenario's sample time, the measurement
    variance its sensor and filter give, ``filter.process_noise`` and ``filter.initial_covariance``.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    filterpy.kalman.KalmanFilter
        One axis's filter, as :func:`~mrcontrol.blocks.kalman.kalman_design` returns it.

    Examples
    --------
    >>> scenario_kalman_design(Scenario().updated({"filter.placement": "kalman"})).P.shape
    (3, 3)
    """
    sc = _scenario(scenario, "scenario_kalman_design")
    f = sc.filter
    return kalman_design(sc.simulation.sample_time, measurement_variance(sc.sensor, f), f.process_noise,
                         f.initial_covariance and np.array(f.initial_covariance))


def build_blocks(scenario: Scenario) -> dict[str, control.NonlinearIOSystem]:
    """The blocks of Fig. 3-1 for ``scenario``, as a dict name → ``control.NonlinearIOSystem``.

    Each block comes from its public factory (:func:`~mrcontrol.blocks.controller.controller_block`,
    :func:`~mrcontrol.blocks.plant.sampled_plant`, …), as a user composing the diagram by hand would
    build it; the batched runner steps the same kernels (equal to the last bit:
    ``tests/test_agreement.py``). The noise source draws its table from
    ``numpy.random.default_rng(simulation.seed)``, and the seed is one of its parameters.

    Parameters
    ----------
    scenario : Scenario

    Examples
    --------
    >>> blocks = build_blocks(Scenario())
    >>> {name: b.dt for name, b in blocks.items() if b.dt is not None}
    {'ctrl': 0.002, 'plant': 0.002}
    """
    sc, sim = _scenario(scenario, "build_blocks"), scenario.simulation
    n, L, f = sc.n_axes, sim.sample_time, sc.filter
    blocks = [
        trajectory_source(sc.trajectory), flow_source(sc.flow, sc.flow_direction, dt=L),
        disturbance_source(sc.disturbance, sc.up),
        sensor_noise_source(sc.sensor, sim.n_steps + 1, n, L, seed=sim.seed), sensor_block(n),
        controller_block(sc.controller, n, L, mode=PLACEMENT_ESTIMATES[f.placement], time_constant=f.time_constant),
        saturation_block(sc.actuator, n),
        sampled_plant(sc.bead, sc.blood, sc.up, n, L, n_substeps=sim.substeps),
        error_block(n),
    ]
    if f.placement in ("feedback", "command"):
        signal, name = ("y", "yfilt") if f.placement == "feedback" else ("u", "ufilt")
        blocks.append(lowpass_block(f.time_constant, n, L, signal=signal, name=name))
    elif f.placement == "kalman":                # its P_0 enters through initial_state
        blocks.append(kalman_block(n, L, f.measurement_variance, f.process_noise, sensor=sc.sensor, name="kf"))
    elif f.placement == "observer":              # its P_0 and d̂_0 too
        blocks.append(observer_block(n, L, f, sensor=sc.sensor, Gbar=sc.controller.Gbar, name=OBSERVER_NAME))
    return {b.name: b for b in blocks}


def loop_connections(placement: str) -> list[list[str]]:
    """The signal connections of Fig. 3-1 for a filter placement, as :func:`control.interconnect` takes them.

    Parameters
    ----------
    placement : str
        ``scenario.filter.placement``, one of :data:`~mrcontrol.placements.PLACEMENTS`:
        ``"feedback"`` adds the filter ``yfilt``, ``"command"`` ``ufilt``, ``"kalman"`` ``kf``,
        ``"observer"`` ``obs``; the others wire the loop without a filter block.

    Returns
    -------
    list of list of str
        ``[destination, source]`` pairs of ``"block.signal"`` names, e.g. ``["plant.u", "sat.u_sat"]``.

    Examples
    --------
    >>> [c for c in loop_connections("feedback") if c[0].startswith(("ctrl.y", "yfilt"))]
    [['ctrl.y', 'yfilt.y_f'], ['yfilt.y', 'sensor.y']]
    """
    feed = {"feedback": "yfilt.y_f", "kalman": "kf.p_hat", "observer": "obs.p_hat"}.get(placement, "sensor.y")
    cmd = "ufilt.u_f" if placement == "command" else "ctrl.u"
    conns = [
        ["sensor.p", "plant.p"], ["sensor.n", "noise.n"],
        ["ctrl.y", feed], ["ctrl.p_d", "traj.p_d"], ["ctrl.v_d", "traj.v_d"], ["ctrl.a_d", "traj.a_d"],
        ["ctrl.u_sat", "sat.u_sat"], ["ctrl.u_cmd", cmd], ["sat.u", cmd],
        ["plant.u", "sat.u_sat"], ["plant.v_f", "flow.v_f"], ["plant.d", "dist.d"],
        ["err.p_d", "traj.p_d"], ["err.p", "plant.p"],
    ]
    if placement == "feedback":
        conns.append(["yfilt.y", "sensor.y"])
    elif placement == "command":
        conns.append(["ufilt.u", "ctrl.u"])
    elif placement in ESTIMATORS:
        est = ESTIMATORS[placement][0]
        conns += [[f"{est}.y", "sensor.y"], ["ctrl.v_hat", f"{est}.v_hat"], ["ctrl.a_hat", f"{est}.a_hat"]]
        if placement == "observer":
            conns.append(["obs.u_sat", "sat.u_sat"])
    return conns


#: The old private names of :func:`loop_connections` and :func:`scenario_kalman_design`, kept while
#: mrcontrol.studies imports them.
_connections, _kalman = loop_connections, scenario_kalman_design

_OUTPUT_SOURCES = {"p": "plant.p", "v": "plant.v", "p_d": "traj.p_d", "e": "err.e",
                   "u": "ctrl.u", "u_sat": "sat.u_sat", "y": "sensor.y"}


def build_loop(scenario: Scenario | None = None) -> OrderedLoop:
    """Assemble Fig. 3-1 for a scenario with :func:`control.interconnect`.

    Parameters
    ----------
    scenario : Scenario, optional
        Default: ``Scenario()``, the thesis's Fig. 3-5b run.

    Returns
    -------
    OrderedLoop
        A ``control.InterconnectedSystem`` that finds its signals in one pass in feedthrough order
        (:mod:`mrcontrol.scheduling`). Discrete-time (``dt = L``), no inputs, named ``"loop"``.
        Outputs ``p[i]``, ``v[i]``, ``p_d[i]``, ``e[i]``, ``u[i]``, ``u_sat[i]``, ``y[i]`` for each axis i
        (SI units), and with the Kalman estimator also ``p_hat[i]``, ``v_hat[i]``, ``a_hat[i]`` (the observer
        adds ``d_hat[i]``). Its subsystems are ``traj``, ``flow``, ``dist``, ``noise``, ``sensor``, ``ctrl``,
        ``sat``, ``plant`` and ``err``, plus ``yfilt`` (feedback filter), ``ufilt`` (command filter), ``kf``
        (Kalman estimator) or ``obs`` (disturbance observer) by ``scenario.filter.placement``.
    """
    scenario = Scenario() if scenario is None else _scenario(scenario, "build_loop")
    n = scenario.n_axes
    blocks = build_blocks(scenario)
    names = loop_outputs(scenario)
    est, outs = ESTIMATORS.get(scenario.filter.placement, ("", ()))
    sources = {**_OUTPUT_SOURCES, **{s: f"{est}.{s}" for s in outs}}
    return ordered(control.interconnect(
        list(blocks.values()), connections=loop_connections(scenario.filter.placement), inplist=[],
        outlist=[sources[s] for s in names], outputs=[f"{s}[{i}]" for s in names for i in range(n)],
        name="loop"))


def loop_outputs(scenario: Scenario) -> list[str]:
    """Base names of the loop's outputs, in order: :data:`LOOP_OUTPUTS`, and an estimator's estimates.

    Parameters
    ----------
    scenario : Scenario

    Examples
    --------
    >>> loop_outputs(Scenario().updated({"filter.placement": "kalman"}))[-3:]
    ['p_hat', 'v_hat', 'a_hat']
    >>> loop_outputs(Scenario().updated({"filter.placement": "observer"}))[-4:]
    ['p_hat', 'v_hat', 'a_hat', 'd_hat']
    """
    _scenario(scenario, "loop_outputs")
    return list(LOOP_OUTPUTS) + list(ESTIMATORS.get(scenario.filter.placement, ("", ()))[1])


@functools.lru_cache(maxsize=64)
def _rest_parts(start):
    # the blocks' states at rest at the start (a tuple): read-only arrays, shared by the calls
    p0 = np.asarray(start, dtype=float)
    parts = {"ctrl": controller_initial_state(p0), "plant": np.concatenate([p0, np.zeros_like(p0)]),
             "yfilt": p0, "ufilt": np.zeros_like(p0)}
    for a in parts.values():
        a.setflags(write=False)
    return parts


def _initial_parts(scenario):
    p0 = np.asarray(scenario.trajectory.start, dtype=float)
    parts = dict(_rest_parts(tuple(p0.tolist())))
    if scenario.filter.placement == "kalman":
        parts["kf"] = kalman_initial_state(p0, scenario_kalman_design(scenario).P)
    elif scenario.filter.placement == "observer":
        d0 = rest_acceleration(scenario) if scenario.filter.prior == "model" else 0.0
        parts[OBSERVER_NAME] = observer_initial_state(p0, scenario_kalman_design(scenario).P, d0)
    return parts


def rest_acceleration(scenario: Scenario) -> np.ndarray:
    """The bead's acceleration at rest at t = 0 with no command, m/s², shape (n_axes,) (eq. 3-1).

    Its apparent weight, the drag of the flow at t = 0 and the disturbance then: the observer's prior
    (``filter.prior = "model"``), a model assumption.

    Parameters
    ----------
    scenario : Scenario

    Examples
    --------
    >>> [round(float(a), 4) for a in rest_acceleration(Scenario().updated({"blood.flow.mean": 0.0}))]
    [-8.5102]
    """
    sc = _scenario(scenario, "rest_acceleration")
    k = plant_parameters(plant_constants(sc.bead, sc.blood, sc.up)).constants
    v_f = (np.asarray(sc.flow(0.0), dtype=float) * sc.flow_direction)[:, None]
    d = (disturbance_force(0.0, sc.disturbance.force, sc.disturbance.start) * sc.up)[:, None]
    zero = np.zeros_like(v_f)
    return plant_acceleration(zero, zero, v_f, d, k)[:, 0]


def _extra(extra, loop):
    # the extra initial states: a dict of a block of the loop → finite numbers
    if extra is None:
        return {}
    if not isinstance(extra, Mapping):
        raise ParameterError(f"initial_state(extra={_short(extra)}): must be a dict of block name → its state")
    names = [sys.name for sys in loop.syslist]
    out = {}
    for name, value in extra.items():
        if name not in names:
            raise ParameterError(f"initial_state: extra names {name!r}, not a block of the loop; its blocks are "
                                 f"{', '.join(map(str, names))}")
        try:
            v = np.asarray(value)
        except (ValueError, TypeError):
            v = np.asarray(None)
        if v.dtype.kind not in "buif" or not np.all(np.isfinite(v)):
            raise ParameterError(f"initial_state: extra[{name!r}] = {_short(value)}: must be finite real numbers")
        out[name] = v.astype(float).reshape(-1)
    return out


def initial_state(scenario: Scenario, loop: control.InterconnectedSystem,
                  extra: Mapping[str, ArrayLike] | None = None) -> np.ndarray:
    """The loop's initial state: at rest at the trajectory's start (shape (loop.nstates,)).

    The plant is at ``trajectory.start`` with zero velocity; the controller's delayed measurements equal
    the start and its previous commands and integral are 0 (so the bead first sinks under its weight);
    a feedback filter starts at the start, a command filter at 0, the Kalman filter at the start at rest
    with its initial covariance.

    Parameters
    ----------
    scenario : Scenario
    loop : control.InterconnectedSystem
        The scenario's loop, as :func:`build_loop` names its blocks, or one with blocks of one's own
        (:func:`~mrcontrol.compose.insert_block`, :func:`~mrcontrol.compose.replace_block`).
    extra : dict, optional
        Block name → its initial state, for blocks :func:`build_loop` does not make (or to override
        one it does).

    Raises
    ------
    ParameterError
        For a block with states whose initial state is not known, or an ``extra`` of the wrong length.
    """
    _scenario(scenario, "initial_state")
    if not isinstance(loop, control.InterconnectedSystem):
        raise ParameterError(f"initial_state(loop={_short(loop)}): must be a control.InterconnectedSystem, "
                             "e.g. mrcontrol.build_loop(scenario)")
    parts = {**_initial_parts(scenario), **_extra(extra, loop)}
    unknown = [sys.name for sys in loop.syslist if sys.nstates and sys.name not in parts]
    if unknown:
        raise ParameterError(f"initial_state: no initial state known for block(s) {', '.join(unknown)}; "
                             "give it as extra={name: state}, or name the blocks as build_loop() does")
    for sys in loop.syslist:
        if sys.nstates and parts[sys.name].size != sys.nstates:
            raise ParameterError(f"initial_state: block {sys.name!r} has {sys.nstates} states, its initial "
                                 f"state {parts[sys.name].size} values")
    return np.concatenate([parts[sys.name] for sys in loop.syslist if sys.nstates])

