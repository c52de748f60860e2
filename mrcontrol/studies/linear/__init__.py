"""The linear analysis of the block diagram, one idea per module (``mrcontrol.studies.linear_analysis``
re-exports their public names under the path they had):

- :mod:`~mrcontrol.studies.linear.desired`: the desired error dynamics and the sliding manifold;
- :mod:`~mrcontrol.studies.linear.operating_point`: the hover scenario, its trim command, the operating
  point of the sampled closed loop and batched runs started from it;
- :mod:`~mrcontrol.studies.linear.limit`: the linearised closed loop and the Ḡ stability limit (linear
  and nonlinear);
- :mod:`~mrcontrol.studies.linear.margins`: loop margins at the actuator input, per axis and in the
  vessel frame;
- :mod:`~mrcontrol.studies.linear.noise`: the noise paths and the variance they predict;
- :mod:`~mrcontrol.studies.linear.common`: what they share (the error, the finite-difference step, the
  loop with the TSM term off, the states nothing depends on, the diagram's connections).
"""

__all__ = []
