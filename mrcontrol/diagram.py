"""The Fig. 3-1 closed loop: blocks wired by signal name with :func:`control.interconnect`.

Its picture, ``docs/fig-3-1.svg``, is drawn from the live interconnection by :mod:`mrcontrol.drawing`
(``mrcontrol diagram`` for any scenario): ``traj`` feeds ``ctrl``; ``ctrl → [ufilt] → sat → plant →
sensor → [yfilt | kf] → ctrl``, with ``flow``, ``dist`` and ``noise`` entering the plant and the sensor, and
``u_sat`` and the command as sent on (``u_cmd``) fed back to ``ctrl``.

The loop runs at the controller period L: ``ctrl``, ``plant`` and the filters are discrete-time blocks
with ``dt = L`` (the plant integrates each period with its inputs held); every other block is static
with ``dt=None``. python-control refuses to connect a ``dt=0`` system to a ``dt>0`` one, which is why
the plant in the loop is :func:`~mrcontrol.blocks.plant.sampled_plant`.

The blocks are built from their kernels (:mod:`mrcontrol.blocks`): :func:`build_kernels` makes them for
one scenario or a batch of scenarios, :func:`build_blocks` wraps one scenario's kernels as python-control
systems, and the batched runner of :mod:`mrcontrol.batch` steps the same kernels over many members.
"""

import control
import numpy as np

from .blocks.actuator import saturation_block, saturation_kernel
from .blocks.controller import (
    ControlGains, control_gains, controller_block, controller_initial_state, controller_kernel,
)
from .blocks.environment import disturbance_kernel, disturbance_source, flow_kernel, flow_source, flow_speed
from .blocks.filters import (
    PLACEMENT_ESTIMATES, kalman_block, kalman_design, kalman_initial_state, kalman_kernel, lowpass_block,
    lowpass_kernel, measurement_variance,
)
from .blocks.kernel import Kernel, io_block, vector_labels
from .blocks.plant import PlantConstants, plant_constants, plant_kernel, sampled_plant
from .blocks.sensor import noise_kernel, noise_source, noise_table, sensor_block, sensor_kernel
from .blocks.trajectory import trajectory_kernel, trajectory_source
from .errors import ParameterError
from .scenario import Scenario

__all__ = ["LOOP_OUTPUTS", "KALMAN_OUTPUTS", "build_kernels", "build_blocks", "build_loop", "error_block",
           "error_kernel", "initial_state", "loop_outputs"]

#: Output signals of the closed loop, each a vector over the axes (``p[0]``, …).
LOOP_OUTPUTS = ("p", "v", "p_d", "e", "u", "u_sat", "y")
#: Extra outputs of a loop with the Kalman estimator: its position, velocity and acceleration estimates.
KALMAN_OUTPUTS = ("p_hat", "v_hat", "a_hat")


def error_kernel(n_axes):
    """Kernel of :func:`error_block`.

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.
    """
    def output(t, x, u):
        return u[:n_axes] - u[n_axes:]

    return Kernel(inputs=tuple(vector_labels("p_d", n_axes) + vector_labels("p", n_axes)),
                  outputs=tuple(vector_labels("e", n_axes)), output=output)


def error_block(n_axes, *, name="err"):
    """Summing junction ``e = p_d - p``: static, inputs ``p_d[i]``, ``p[i]``; outputs ``e[i]`` (m).

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.
    name : str
        System name.

    Examples
    --------
    >>> err = error_block(2)
    >>> err.input_labels, err.output(0.0, [], [0.01, 0.01, 0.0, 0.0025]).tolist()
    (['p_d[0]', 'p_d[1]', 'p[0]', 'p[1]'], [0.01, 0.0075])
    """
    return io_block(error_kernel(n_axes), name=name, dt=None)


def _stack(values):
    """One member's value when all agree, else the batch: shape (B,), or (n_axes, B) for per-axis
    values (columns of shape (n_axes, 1))."""
    if all(np.array_equal(v, values[0]) for v in values[1:]):
        v = values[0]
        return v if isinstance(v, np.ndarray) else float(v)
    if any(np.ndim(v) == 2 for v in values):
        n = max(np.shape(v)[0] for v in values if np.ndim(v) == 2)
        return np.concatenate([np.broadcast_to(np.asarray(v, dtype=float), (n, 1)) for v in values], axis=1)
    return np.asarray(values, dtype=float)


def _structure(sc):
    point, unit = sc.geometry
    return (sc.axes, sc.simulation.sample_time, sc.simulation.duration, sc.simulation.substeps,
            sc.trajectory, sc.flow.function, sc.controller.acceleration_estimate, sc.actuator.limit,
            sc.filter.placement, point.tolist(), unit.tolist())


def _check_batch(scenarios):
    if not scenarios:
        raise ParameterError("scenarios = []: need at least one scenario")
    first = _structure(scenarios[0])
    for i, sc in enumerate(scenarios[1:], 1):
        if _structure(sc) != first:
            raise ParameterError(
                f"scenarios[{i}]: differs from scenarios[0] in structure (axes, sample time, duration, "
                "sub-steps, trajectory, flow function, acceleration estimate, actuator limit mode, "
                "filter placement or vessel axis); batch only members that differ in parameter values")


def build_kernels(scenarios):
    """The kernels of Fig. 3-1 for one scenario or a batch of structurally equal scenarios.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        Members may differ in any parameter value (gains, bead, blood, flow, u_max, disturbance,
        noise seed, filter time constant and Kalman settings); not in structure (see the error).

    Returns
    -------
    dict
        Block name → :class:`~mrcontrol.blocks.Kernel`, parameters stacked as batch arrays.
    """
    scenarios = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    _check_batch(scenarios)
    sc0 = scenarios[0]
    sim = sc0.simulation
    n, L = sc0.n_axes, sim.sample_time
    col = lambda f: _stack([f(s) for s in scenarios])          # noqa: E731

    tables = [noise_table(s.sensor, sim.n_steps + 1, n, np.random.default_rng(s.simulation.seed))
              for s in scenarios]
    consts = [plant_constants(s.bead, s.blood, s.up) for s in scenarios]
    k = PlantConstants(*(_stack([c[i] for c in consts]) for i in range(6)),
                       weight=np.stack([c.weight for c in consts], axis=-1))
    gains = [control_gains(s.controller) for s in scenarios]
    g = ControlGains(*(_stack([gg[i] for gg in gains]) for i in range(8)), central=gains[0].central)

    if sc0.flow.function is not None:
        speed = sc0.flow
    else:
        mean, amp, freq = col(lambda s: s.flow.mean), col(lambda s: s.flow.amplitude), col(lambda s: s.flow.frequency)
        speed = lambda t: flow_speed(t, mean, amp, freq)        # noqa: E731

    placement = sc0.filter.placement
    kernels = {
        "traj": trajectory_kernel(sc0.trajectory),
        "flow": flow_kernel(speed, sc0.flow_direction),
        "dist": disturbance_kernel(col(lambda s: s.disturbance.force), col(lambda s: s.disturbance.start), sc0.up),
        "noise": noise_kernel(np.stack(tables, axis=1), L),
        "sensor": sensor_kernel(n),
        "ctrl": controller_kernel(g, n, L, PLACEMENT_ESTIMATES[placement],
                                  col(lambda s: s.filter.time_constant)),
        "sat": saturation_kernel(col(lambda s: s.actuator.limit_value), n,
                                 sc0.actuator.limit == "norm"),
        "plant": plant_kernel(k, n, L, sim.substeps),
        "err": error_kernel(n),
    }
    if placement == "feedback":
        kernels["yfilt"] = lowpass_kernel(col(lambda s: s.filter.time_constant), n, L, signal="y")
    elif placement == "command":
        kernels["ufilt"] = lowpass_kernel(col(lambda s: s.filter.time_constant), n, L, signal="u")
    elif placement == "kalman":
        designs = [_kalman(s) for s in scenarios]
        Q = np.stack([d.Q for d in designs], axis=-1)
        kernels["kf"] = kalman_kernel(designs[0].F, Q, _stack([d.R[0, 0] for d in designs]), n)
    return kernels


def _kalman(sc):
    f = sc.filter
    return kalman_design(sc.simulation.sample_time, measurement_variance(sc.sensor, f), f.process_noise,
                         f.initial_covariance and np.array(f.initial_covariance))


def build_blocks(scenario):
    """The blocks of Fig. 3-1 for ``scenario``, as a dict name → ``control.NonlinearIOSystem``.

    Each block comes from its public factory (:func:`~mrcontrol.blocks.controller.controller_block`,
    :func:`~mrcontrol.blocks.plant.sampled_plant`, …), as a user composing the diagram by hand would
    build it; the batched runner steps the same kernels (:func:`build_kernels`, equal to the last bit:
    ``tests/test_agreement.py``). The noise table is drawn here from
    ``numpy.random.default_rng(scenario.simulation.seed)``.

    Parameters
    ----------
    scenario : Scenario

    Examples
    --------
    >>> blocks = build_blocks(Scenario())
    >>> {name: b.dt for name, b in blocks.items() if b.dt is not None}
    {'ctrl': 0.002, 'plant': 0.002}
    """
    sc, sim = scenario, scenario.simulation
    n, L, f = sc.n_axes, sim.sample_time, sc.filter
    table = noise_table(sc.sensor, sim.n_steps + 1, n, np.random.default_rng(sim.seed))
    blocks = [
        trajectory_source(sc.trajectory), flow_source(sc.flow, sc.flow_direction),
        disturbance_source(sc.disturbance, sc.up), noise_source(table, L), sensor_block(n),
        controller_block(sc.controller, n, L, mode=PLACEMENT_ESTIMATES[f.placement], time_constant=f.time_constant),
        saturation_block(sc.actuator, n),
        sampled_plant(plant_constants(sc.bead, sc.blood, sc.up), n, L, n_substeps=sim.substeps),
        error_block(n),
    ]
    if f.placement in ("feedback", "command"):
        signal, name = ("y", "yfilt") if f.placement == "feedback" else ("u", "ufilt")
        blocks.append(lowpass_block(f.time_constant, n, L, signal=signal, name=name))
    elif f.placement == "kalman":
        kf = _kalman(sc)                  # its P_0 enters through initial_state
        blocks.append(kalman_block(n, L, kf.R[0, 0], f.process_noise, name="kf"))
    return {b.name: b for b in blocks}


def _connections(placement):
    feed = {"feedback": "yfilt.y_f", "kalman": "kf.p_hat"}.get(placement, "sensor.y")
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
    elif placement == "kalman":
        conns += [["kf.y", "sensor.y"], ["ctrl.v_hat", "kf.v_hat"], ["ctrl.a_hat", "kf.a_hat"]]
    return conns


_OUTPUT_SOURCES = {"p": "plant.p", "v": "plant.v", "p_d": "traj.p_d", "e": "err.e",
                   "u": "ctrl.u", "u_sat": "sat.u_sat", "y": "sensor.y"}


def build_loop(scenario=None):
    """Assemble Fig. 3-1 for a scenario with :func:`control.interconnect`.

    Parameters
    ----------
    scenario : Scenario, optional
        Default: ``Scenario()``, the thesis's Fig. 3-5b run.

    Returns
    -------
    control.InterconnectedSystem
        Discrete-time (``dt = L``), no inputs, named ``"loop"``. Outputs ``p[i]``, ``v[i]``, ``p_d[i]``,
        ``e[i]``, ``u[i]``, ``u_sat[i]``, ``y[i]`` for each axis i (SI units), and with the Kalman
        estimator also ``p_hat[i]``, ``v_hat[i]``, ``a_hat[i]``. Its subsystems are
        ``traj``, ``flow``, ``dist``, ``noise``, ``sensor``, ``ctrl``, ``sat``, ``plant`` and ``err``,
        plus ``yfilt`` (feedback filter), ``ufilt`` (command filter) or ``kf`` (Kalman estimator)
        by ``scenario.filter.placement``.
    """
    scenario = Scenario() if scenario is None else scenario
    n = scenario.n_axes
    blocks = build_blocks(scenario)
    names = loop_outputs(scenario)
    sources = {**_OUTPUT_SOURCES, **{s: f"kf.{s}" for s in KALMAN_OUTPUTS}}
    return control.interconnect(
        list(blocks.values()), connections=_connections(scenario.filter.placement), inplist=[],
        outlist=[sources[s] for s in names], outputs=[f"{s}[{i}]" for s in names for i in range(n)],
        name="loop")


def loop_outputs(scenario):
    """Base names of the loop's outputs, in order: :data:`LOOP_OUTPUTS`, and the Kalman estimates.

    Parameters
    ----------
    scenario : Scenario

    Examples
    --------
    >>> loop_outputs(Scenario().updated({"filter.placement": "kalman"}))[-3:]
    ['p_hat', 'v_hat', 'a_hat']
    """
    return list(LOOP_OUTPUTS) + (list(KALMAN_OUTPUTS) if scenario.filter.placement == "kalman" else [])


def _initial_parts(scenario):
    p0 = np.asarray(scenario.trajectory.start, dtype=float)
    parts = {"ctrl": controller_initial_state(p0), "plant": np.concatenate([p0, np.zeros_like(p0)]),
             "yfilt": p0, "ufilt": np.zeros_like(p0)}
    if scenario.filter.placement == "kalman":
        parts["kf"] = kalman_initial_state(p0, _kalman(scenario).P)
    return parts


def initial_state(scenario, loop):
    """The loop's initial state: at rest at the trajectory's start (shape (loop.nstates,)).

    The plant is at ``trajectory.start`` with zero velocity; the controller's delayed measurements equal
    the start and its previous commands and integral are 0 (so the bead first sinks under its weight);
    a feedback filter starts at the start, a command filter at 0, the Kalman filter at the start at rest
    with its initial covariance.

    Parameters
    ----------
    scenario : Scenario
    loop : control.InterconnectedSystem
        The scenario's loop, as :func:`build_loop` names its blocks.
    """
    parts = _initial_parts(scenario)
    unknown = [sys.name for sys in loop.syslist if sys.nstates and sys.name not in parts]
    if unknown:
        raise ParameterError(f"initial_state: no initial state known for subsystem(s) {', '.join(unknown)}; "
                             "name the blocks as build_loop() does")
    return np.concatenate([parts[sys.name] for sys in loop.syslist if sys.nstates])
