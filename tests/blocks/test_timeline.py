"""A source kernel's timeline (its outputs at every time at once) equals its output at each time, bit for bit.

The batched runner tabulates a source every member shares through its timeline, and the python-control
path calls the output one time point at a time, so the engines agree only if the two are the same bits.
"""

import dataclasses

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.blocks.environment import Disturbance, FlowProfile
from mrcontrol.blocks.sensor import Sensor

TIMES = np.arange(0, 2501) * 0.002          # the thesis run's sample times
KERNELS = {
    "trajectory 1-D": lambda: mr.trajectory_kernel(mr.trajectory_preset("thesis-1d")),
    "trajectory 2-D": lambda: mr.trajectory_kernel(mr.trajectory_preset("thesis-2d")),
    "flow": lambda: mr.flow_kernel(FlowProfile(), [1.0]),
    "flow, 45°, fast": lambda: mr.flow_kernel(FlowProfile(mean=0.1, amplitude=0.07, frequency=3.3), [1.0, 1.0]),
    "disturbance": lambda: mr.disturbance_kernel(Disturbance(force=-2.5e-6, start=1.0), [1.0]),
    "disturbance at a sample": lambda: mr.disturbance_kernel(Disturbance(force=3e-6, start=0.004), [0.0, 1.0]),
    "noise": lambda: mr.sensor_noise_kernel(Sensor("uniform", 1e-4), len(TIMES), 1, 0.002, seed=4),
}


@pytest.mark.parametrize("name", list(KERNELS))
def test_timeline_equals_the_output_at_each_time(name):
    k = KERNELS[name]()
    p = k.prepared()
    table = k.timeline(TIMES, p)
    each = np.concatenate([np.asarray(k.output(t, None, None, p), dtype=float) for t in TIMES.tolist()], axis=1)
    assert table.shape == (len(k.outputs), len(TIMES))
    np.testing.assert_array_equal(table, each)
    assert np.ptp(table, axis=1).max() > 0                      # it moves: not a constant that would pass


def test_the_batched_runner_uses_the_timeline_of_a_shared_source():
    sc = mr.Scenario().updated({"simulation.duration": 0.1})
    calls = []
    loop = mr.build_loop(sc)
    traj = next(s for s in loop.syslist if s.name == "traj")

    def fake(times, p):
        calls.append(len(times))
        return np.zeros((3, len(times)))

    traj.kernel = dataclasses.replace(traj.kernel, timeline=fake)
    res = mr.batch_response(loop, sc.simulation.times, mr.initial_state(sc, loop), record=["p_d"])
    assert calls == [len(sc.simulation.times)]                 # tabulated once, not called per step
    assert not res.signals["p_d"].any()                         # and what it tabulated is what ran


def test_the_noise_timeline_rounds_as_its_output_between_before_and_beyond_its_samples():
    # half-way times (round half to even), times before the table and past its end: the table's index is
    # clipped, as the output's is
    k = mr.sensor_noise_kernel(Sensor("uniform", 1e-4), 7, 2, 0.002, seed=9)
    p = k.prepared()
    times = np.concatenate([(np.arange(-2, 10) + 0.5) * 0.002, np.arange(-3, 12) * 0.002, [1e-9, 0.0139999]])
    each = np.concatenate([np.asarray(k.output(t, None, None, p)) for t in times.tolist()], axis=1)
    np.testing.assert_array_equal(k.timeline(times, p), each)
    assert len({tuple(c) for c in each.T}) == 7                 # every sample of the table is met
