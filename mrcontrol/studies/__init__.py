"""Studies of the loop, one module per command.

- :mod:`~mrcontrol.studies.linear`: the math of ``mrcontrol analyze``, one module per idea (desired
  dynamics, operating point, the Ḡ limit, margins, noise paths); :mod:`~mrcontrol.studies.linear_analysis`
  re-exports their names under the old path;
- :mod:`~mrcontrol.studies.analysis_report`: ``mrcontrol analyze``; its text
  (:mod:`~mrcontrol.studies.analysis_text`) and figures (:mod:`~mrcontrol.studies.analysis_figures`);
- :mod:`~mrcontrol.studies.filter_comparison`: ``mrcontrol compare-filters``;
- :mod:`~mrcontrol.studies.frontier`: ``mrcontrol compare-filters --frontier``, the Pareto front of the
  placements, tuned on some seeds and judged on disjoint held-out ones;
- :mod:`~mrcontrol.studies.reproduce`: ``mrcontrol reproduce``, the thesis's figures;
- :mod:`~mrcontrol.studies.sweep`: ``mrcontrol sweep``, batched parameter grids; its table
  (:mod:`~mrcontrol.studies.sweep_table`) and pictures (:mod:`~mrcontrol.studies.sweep_figures`);
- :mod:`~mrcontrol.studies.tune`: ``mrcontrol tune``, gain tuning judged on held-out seeds.
"""

__all__ = []
