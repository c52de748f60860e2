"""The batched runner against python-control on every scenario that `mrcontrol reproduce` runs.

Each member's position must equal ``control.input_output_response``'s within 1e-9 m and its command
within 1e-9 T/m. Noise figures run as a two-member batch (seeds 0 and 1) and member 1 is compared, so
that batching members with different noise is covered too.

What this proves, and what it does not: both engines call the same kernels and score them with the
same metrics, so their agreement proves the scheduling, the signal routing and the adapters (the
python-control side runs the blocks of the public factories, the batched side the same kernels with each
member's parameter values prepared and stacked), not the physics, the law, the filters or the metrics themselves. Those are checked
against hand calculations and independent computations in ``tests/blocks/`` and ``tests/studies/``;
members that differ in every per-member parameter are ``tests/test_batch_members.py``, and the runner's
general diagram branches are ``tests/test_batch_diagrams.py``.
"""

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.studies.reproduce import figure_ids, figure_scenario, thesis_figures

SEEDED = {f["id"] for f in thesis_figures()["figures"] if f.get("seeds")}


@pytest.mark.parametrize("fig", figure_ids())
def test_batched_member_equals_input_output_response(fig):
    if fig in SEEDED:
        members = [figure_scenario(fig, seed=0), figure_scenario(fig, seed=1)]
        j = 1
    else:
        members = [figure_scenario(fig)]
        j = 0
    batch = mr.simulate_batch(members, record=("p", "u_sat", "p_d"))
    ref = mr.simulate(members[j])
    p_err = np.max(np.abs(batch.signals["p"][:, j] - mr.signal(ref.response, "p")))
    u_err = np.max(np.abs(batch.signals["u_sat"][:, j] - mr.signal(ref.response, "u_sat")))
    assert p_err <= 1e-9 and u_err <= 1e-9, (p_err, u_err)
    for k, v in ref.metrics.items():
        b = batch.metrics[k][j]
        assert (b == v) if isinstance(v, bool) else b == pytest.approx(v, rel=1e-9, abs=1e-12, nan_ok=True), k
