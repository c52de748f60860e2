"""The Fig. 3-1 block diagram composed by hand from mrcontrol's block factories.

Every block is made by its own factory and the blocks are wired with ``control.interconnect`` by signal
name (``["ctrl.y", "sensor.y"]``), never by index; the loop is then run with
``control.input_output_response`` (python-control's own sweep of the blocks: a loop wired by hand is a
plain ``InterconnectedSystem``; ``mrcontrol.ordered(diagram)`` would evaluate it in one pass). The
scenario is the noisy one of Fig. 3-12b (Gbar = 0.0002, K_tsm = 370, uniform sensor noise of ±0.1 mm,
seed 0). The script checks that the hand-built diagram gives the same true position p as
``mrcontrol.simulate`` and prints the largest difference.

Run:  python examples/custom_diagram.py [--out custom_diagram.png]
"""

import argparse

import control
import matplotlib.pyplot as plt
import numpy as np

import mrcontrol as mr
from mrcontrol.plotting import show_or_save


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="custom_diagram.png", help="PNG to write (default: %(default)s)")
    args = parser.parse_args(argv)

    sc = mr.Scenario().updated({"controller.Gbar": 0.0002, "controller.Ktsm": 370.0, "sensor.noise": "uniform",
                                "sensor.amplitude": 1e-4, "simulation.seed": 0})
    n, L, sim = sc.n_axes, sc.simulation.sample_time, sc.simulation
    rng = np.random.default_rng(sim.seed)                 # the only randomness: the noise table
    blocks = [
        mr.trajectory_source(sc.trajectory, name="traj"),
        mr.flow_source(sc.flow, sc.flow_direction, name="flow"),
        mr.disturbance_source(sc.disturbance, sc.up, name="dist"),
        mr.noise_source(mr.noise_table(sc.sensor, sim.n_steps + 1, n, rng), L, name="noise"),
        mr.sensor_block(n, name="sensor"),
        mr.controller_block(sc.controller, n, L, name="ctrl"),
        mr.saturation_block(sc.actuator, n, name="sat"),
        mr.sampled_plant(sc.bead, sc.blood, sc.up, n, L, n_substeps=sim.substeps, name="plant"),
        mr.error_block(n, name="err"),
    ]
    connections = [
        ["sensor.p", "plant.p"], ["sensor.n", "noise.n"],                    # y = p + n
        ["ctrl.y", "sensor.y"], ["ctrl.p_d", "traj.p_d"], ["ctrl.v_d", "traj.v_d"], ["ctrl.a_d", "traj.a_d"],
        ["sat.u", "ctrl.u"], ["ctrl.u_sat", "sat.u_sat"],                    # u -> u*, fed back
        ["ctrl.u_cmd", "ctrl.u"],                                            # the command sent on
        ["plant.u", "sat.u_sat"], ["plant.v_f", "flow.v_f"], ["plant.d", "dist.d"],
        ["err.p_d", "traj.p_d"], ["err.p", "plant.p"],                       # e = p_d - p
    ]
    outs = ["p", "v", "p_d", "e", "u_sat", "y"]                              # every block output used
    diagram = control.interconnect(
        blocks, connections=connections, inplist=[], name="fig_3_1",
        outlist=["plant.p", "plant.v", "traj.p_d", "err.e", "sat.u_sat", "sensor.y"],
        outputs=[f"{s}[{i}]" for s in outs for i in range(n)])
    resp = control.input_output_response(diagram, sim.times, 0, mr.initial_state(sc, diagram))

    ref, metrics, _ = mr.simulate(sc)
    p, p_ref = mr.signal(resp, "p"), mr.signal(ref, "p")
    print(f"Fig. 3-1 by hand: {len(blocks)} blocks, {diagram.nstates} states, {len(sim.times)} samples")
    print(f"Fig. 3-12b metrics: transient peak {metrics['transient_peak_mm']:.3f} mm, "
          f"hold band {metrics['hold_min_mm']:.3f} ... {metrics['hold_max_mm']:.3f} mm")
    print(f"max |p_custom - p_simulate| = {np.max(np.abs(p - p_ref)):.3e} m")

    t = resp.time
    fig, (ax_e, ax_u) = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    ax_e.plot(t, mr.signal(resp, "e")[0] * 1e3, lw=1, label="hand-built diagram")
    ax_e.plot(t, mr.signal(ref, "e")[0] * 1e3, "--", lw=1, label="mrcontrol.simulate")
    ax_e.set(xlabel="time (s)", ylabel="position error e = p_d - p (mm)", title="position error")
    ax_e.legend(fontsize=8)
    ax_u.plot(t, mr.signal(resp, "u_sat")[0] * 1e3, lw=1)
    ax_u.set(xlabel="time (s)", ylabel="field gradient u* (mT/m)", title="magnetic field gradient")
    for ax in (ax_e, ax_u):
        ax.grid(True, alpha=0.3)
    fig.suptitle("Fig. 3-1 composed by hand; Fig. 3-12b gains (Ḡ = 0.0002, K_tsm = 370), noise ±0.1 mm")
    show_or_save(fig, args.out)


if __name__ == "__main__":
    main()
