"""Studies of the loop, one module per command.

- :mod:`~mrcontrol.studies.linear_analysis`: desired dynamics, operating point, linearisation, the Ḡ
  limit, margins and noise paths (the math of ``mrcontrol analyze``);
- :mod:`~mrcontrol.studies.analysis_report`: ``mrcontrol analyze``, the report and its plots;
- :mod:`~mrcontrol.studies.filter_comparison`: ``mrcontrol compare-filters``;
- :mod:`~mrcontrol.studies.frontier`: ``mrcontrol compare-filters --frontier``, the Pareto front of the
  placements, tuned on some seeds and judged on disjoint held-out ones;
- :mod:`~mrcontrol.studies.reproduce`: ``mrcontrol reproduce``, the thesis's figures;
- :mod:`~mrcontrol.studies.sweep`: ``mrcontrol sweep``, batched parameter grids;
- :mod:`~mrcontrol.studies.tune`: ``mrcontrol tune``, gain tuning judged on held-out seeds.
"""

__all__ = []
