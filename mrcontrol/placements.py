"""Where a filter can sit in the loop of Fig. 3-1, and what the controller estimates for each place.

The placement table is a fact about the loop: the ``[filter]`` section
(:class:`~mrcontrol.blocks.filter_section.Filter`) chooses one of its places, the diagram
(:mod:`mrcontrol.closed_loop`) wires the filter there, and the controller
(:mod:`mrcontrol.blocks.controller`) runs the estimation mode the place needs.

==============  ===================================================  ===================
placement       the filter                                           controller's mode
==============  ===================================================  ===================
none            no filter                                            difference
feedback        low-pass on the measured position (location 1)       difference
command         low-pass on the command (location 2, eq. 2-37)       difference
velocity        filtered differentiator for the velocity (eq. 3-18)  velocity
acceleration    filtered differentiator for the acceleration         acceleration
kalman          the Kalman estimator ``kf``                          external
observer        the disturbance observer ``obs``                     external
==============  ===================================================  ===================
"""

__all__ = ["PLACEMENT_ESTIMATES", "PLACEMENTS"]

#: Where a filter can sit (the keys, in order) and the controller's estimation mode each one needs
#: (the values; see :data:`mrcontrol.blocks.controller.ESTIMATION_MODES`): ``difference`` backward
#: differences (eqs. 2-32, 2-33), ``velocity`` / ``acceleration`` a filtered differentiator (eq. 3-18)
#: for that estimate, ``external`` the estimates of the Kalman block.
PLACEMENT_ESTIMATES = {
    "none": "difference",
    "feedback": "difference",
    "command": "difference",
    "velocity": "velocity",
    "acceleration": "acceleration",
    "kalman": "external",
    "observer": "external",
}
#: Where a filter can sit.
PLACEMENTS = tuple(PLACEMENT_ESTIMATES)
