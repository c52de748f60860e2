"""The blocks of Fig. 3-1, one module per block family.

Each module holds the block's section dataclass (its TOML section), its math as pure numpy functions that
broadcast over a trailing batch axis, its :class:`~mrcontrol.blocks.kernel.Kernel`, and the factory that
wraps the kernel as a ``control.NonlinearIOSystem``:

- :mod:`~mrcontrol.blocks.kernel`: ``Kernel`` and ``io_block``, the adapter every block uses;
- :mod:`~mrcontrol.blocks.physics`: the bead, the blood, weight, drag and magnetic force (eqs. 3-1 to 3-5);
- :mod:`~mrcontrol.blocks.trajectory`: the desired path ``traj`` (eqs. 3-6 to 3-13);
- :mod:`~mrcontrol.blocks.environment`: the blood flow ``flow`` and the disturbance ``dist``;
- :mod:`~mrcontrol.blocks.plant`: the sampled plant ``plant`` (eq. 3-1, RK4 with the inputs held);
- :mod:`~mrcontrol.blocks.controller`: the TDC + TSM law ``ctrl`` (eqs. 2-15, 2-28 to 2-33);
- :mod:`~mrcontrol.blocks.actuator`: the gradient coil's limit ``sat`` (eq. 2-31);
- :mod:`~mrcontrol.blocks.sensor`: the noise source ``noise`` and the sensor ``sensor``;
- :mod:`~mrcontrol.blocks.filter_section`: the ``[filter]`` section, read by the three modules below
  (which of its places the loop uses is :mod:`mrcontrol.placements`);
- :mod:`~mrcontrol.blocks.lowpass`: the low-pass filters ``yfilt``/``ufilt`` (eq. 2-36) and the filtered
  differentiator of eq. 3-18;
- :mod:`~mrcontrol.blocks.kalman`: the Kalman estimator ``kf`` and the kernel skeleton it shares with
  the observer;
- :mod:`~mrcontrol.blocks.observer`: the input-aware disturbance observer ``obs``;
- :mod:`~mrcontrol.blocks.filters`: the names of earlier releases from the four modules above.

The diagram that wires them is :mod:`mrcontrol.closed_loop`.
"""

from .kernel import Kernel, io_block, vector_labels

__all__ = ["Kernel", "io_block", "vector_labels"]
