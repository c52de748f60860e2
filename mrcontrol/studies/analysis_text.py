"""The text of ``analysis.md``: every verdict in it is computed from the analysis's numbers."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .._format import markdown_table, num

__all__ = ["analysis_markdown", "break_name"]


def _z(a, b):
    return f"{a:.4g}" if b == 0 else f"{a:.4g} {'+' if b > 0 else '−'} {abs(b):.4g}j"


def _pct(a, b):
    return f"{(a / b - 1) * 100:+.2g} %"


def analysis_markdown(r: Mapping[str, Any]) -> str:
    """The ``analysis.md`` text: every verdict in it is computed from ``r``'s numbers.

    Parameters
    ----------
    r : dict
        A result of :func:`analyze`.

    Returns
    -------
    str
    """
    lines = ["# mrcontrol analyze", ""]
    for section in (_md_desired, _md_loop, _md_limit, _md_margins, _md_noise):
        lines += section(r) + [""]
    return "\n".join(lines)


def break_name(key: str) -> str:
    """Words for a break point: ``axes:x`` or ``axis x`` → "at axis x", ``vessel_frame:along`` → "along the
    vessel", ``across`` → "across the vessel".

    Parameters
    ----------
    key : str
        A break point as :func:`~mrcontrol.studies.linear.margins.multiaxis_margins` names it
        (``axes:<axis>``, ``vessel_frame:<name>``, ``axis <axis>`` or a vessel-frame name).

    Returns
    -------
    str

    Examples
    --------
    >>> break_name("axes:x"), break_name("vessel_frame:along"), break_name("across 2")
    ('at axis x', 'along the vessel', 'across the vessel (2)')
    """
    name = key.split(":", 1)[-1].removeprefix("axis ")
    if key.startswith("axes:") or key.startswith("axis "):
        return f"at axis {name}"
    if name.startswith("across"):
        return "across the vessel" + (f" ({name[7:]})" if name[7:] else "")
    return f"{name} the vessel"


def _md_desired(r):
    op = r["operating_point"]
    return [
        "## Desired dynamics", "",
        f"s² + K_d s + K_p (eq. 2-9): poles {', '.join(_z(a, b) for a, b in r['desired_poles'])}, natural "
        f"frequency {r['natural_frequency']:.4g} rad/s, damping ratio {r['damping_ratio']:.4g}, 2 % settling time "
        f"{r['settling_time_2pct']:.4g} s. The sliding manifold (eq. 2-20) as e → x is (s² + K_d s + K_p)/s: zeros "
        "at the desired poles, a pole at 0 from its integral.", "",
        "## Operating point", "",
        f"Hover at p = {[float(f'{p:.4g}') for p in op['position']]} m (axes {', '.join(op.get('axes', []))}) "
        f"against a constant {op['flow_speed']:.4g} m/s flow, force {op['force']:.4g} N: "
        "`control.find_operating_point` on the sampled closed loop gives the trim command "
        f"{', '.join(f'{u * 1e3:.4g}' for u in op['trim_command_found'])} mT/m; the force balance by hand "
        f"V M u = W_a + F_d - d gives {', '.join(f'{u * 1e3:.4g}' for u in op['trim_command_hand'])} mT/m.",
    ]


def _md_loop(r):
    rho = r["closed_loop_spectral_radius"]
    rows = sorted(zip(r["closed_loop_eigenvalues"], r["continuous_poles"]),
                  key=lambda p: -abs(complex(*p[0])))
    table = markdown_table(["#", "z", "|z|", "continuous equivalent log(z)/L (1/s)"],
                           [[i, _z(*z), f"{abs(complex(*z)):.4g}", _z(*s) if np.all(np.isfinite(s)) else "none (z = 0)"]
                            for i, (z, s) in enumerate(rows, 1)])
    return ["## The sampled closed loop", "",
            f"`control.linearize` of the loop at that point: spectral radius {rho:.4g} "
            f"({'stable' if rho < 1 else 'unstable'}). Its {len(rows)} poles, largest |z| first:", ""] + table + [
            "", r["tsm_note"]]


def _md_limit(r):
    g, nl, gt = r["gbar_critical"], r["gbar_critical_nonlinear"]["delayed"], r["true_tdc_gain"]
    op = r["operating_point"]
    lines = [
        "## The Ḡ stability limit", "", *([r["gbar_limit_note"], ""] if "gbar_limit_note" in r else []),
        f"Critical Ḡ where the spectral radius reaches 1, at {op['flow_speed']:.4g} m/s: **{num(g['delayed'])}** "
        f"with the delayed acceleration estimate" + (f" (nonlinear simulation, the bead displaced along and across "
        f"the vessel: {num(nl)}, {_pct(nl, g['delayed'])})" if np.isfinite(g["delayed"]) else "") +
        f", **{num(g['central'])}** with the central one. "
        f"The true gain m/(V M) is {gt:.4g} and the classical TDC condition is 0 < Ḡ < 2 m/(V M) = "
        f"{r['classical_tdc_limit']:.4g}.", "",
    ]
    lines += markdown_table(["flow speed (m/s)", "delayed, linear", "delayed, nonlinear", "central, linear"],
                            [[f"{row['flow_speed']:.4g}", num(row["delayed"]), num(row["delayed_nonlinear"]),
                              num(row["central"])] for row in r["gbar_critical_by_flow"]])
    return lines + ["", " ".join(_limit_prose(r))]


def _limit_prose(r):
    g, gt = r["gbar_critical"], r["true_tdc_gain"]
    checks = r["thesis_gbar_checks"]
    verdict = ", ".join(f"Ḡ = {c['gbar']:g} is {'stable' if c['spectral_radius'] < 1 else 'unstable'} "
                        f"(ρ = {c['spectral_radius']:.4g})" for c in checks)
    as_thesis = [c["spectral_radius"] < 1 for c in checks] == [True, False]
    out = ["Why the limit sits there: with Ḡ equal to the true gain m/(V M) the TDC cancels the plant exactly "
           "and the loop has the desired dynamics; the classical condition 0 < Ḡ < 2 m/(V M) holds for an "
           f"estimate without delay. The delayed estimate ({_delayed_estimate(r)}) adds one more period of "
           "delay to the TDC's inner loop, u_k = u_{k-1} + Ḡ(... - p̈_{k-1}), and here its limit "
           f"is {num(g['delayed'] / gt)} m/(V M).",
           f"In this scenario, with the delayed estimate, {verdict}: "
           + ("as the thesis found (Fig. 3-4)." if as_thesis else
              "not the thesis's 1-D verdict (0.003 stable, 0.004 not, Fig. 3-4).") +
           f" With the central estimate (one period less delay) the limit is {num(g['central'] / gt)} m/(V M), "
           "against the classical 2."]
    rows = r["gbar_critical_by_flow"]
    if len(rows) > 1:
        steps = np.diff([row["delayed"] for row in rows])
        first, last = rows[0], rows[-1]
        span = (f"from {num(first['delayed'])} at {first['flow_speed']:.4g} m/s to {num(last['delayed'])} at "
                f"{last['flow_speed']:.4g} m/s")
        out.append(f"Drag adds damping: the limit grows with the flow speed, {span}." if np.all(steps > 0) else
                   f"The limit does not grow with the flow speed everywhere here ({span}).")
    return out


def _delayed_estimate(r):
    placement = r["scenario"].get("filter", {}).get("placement", "none")
    if placement in ("acceleration", "kalman"):
        return f"the {placement} estimator's acceleration of the previous period, â_{{k-1}}"
    return "p̈_{t-L} = (y_{k-1} - 2y_{k-2} + y_{k-3})/L²"


def _md_margins(r):
    m, chk = r["margins"], r["margin_check"]
    rows = [(f"axis {k}", k, v) for k, v in m["axes"].items()]
    rows += [(k, "(" + ", ".join(f"{c:.4g}" for c in v["direction"]) + ")", v) for k, v in m["vessel_frame"].items()]
    head = ["## Loop margins", "", m["definition"], "", *markdown_table(
        ["broken at", "direction", "gain margin", "phase crossover (rad/s)", "phase margin", "gain crossover (rad/s)"],
        [[name, d, num(v["gain_margin"]), num(v["phase_crossover_rad_s"]),
          num(v["phase_margin_deg"], "°") if v["phase_margin_deg"] is not None else "no gain crossover",
          num(v["gain_crossover_rad_s"])] for name, d, v in rows])]
    s = m["smallest"]
    pm = ("|L| never crosses 1 at any break: there is no gain crossover and no phase margin"
          if s["phase_margin_deg"] is None else
          f"the smallest phase margin is {num(s['phase_margin_deg'], '°')} "
          f"(broken {break_name(s['phase_margin_at'])}, at {num(s['gain_crossover_rad_s'])} rad/s)")
    if s["gain_margin"] is None:
        gm = "no phase crossover: no gain increase makes kL reach -1, so there is no gain margin"
    else:
        prod, crit = chk["gbar_times_gain_margin"], chk["gbar_critical"]
        agree = abs(prod / crit - 1) <= 0.01 if np.isfinite(crit) else False
        versus = ("there is no critical Ḡ of the spectral radius to compare it with" if not np.isfinite(crit) else
                  f"against the critical Ḡ {num(crit)} of the spectral radius ({chk['acceleration_estimate']} "
                  "estimate): " + (f"equal within {abs(prod / crit - 1) * 100:.2g} %" if agree else
                                   f"they differ by {_pct(prod, crit)}, so the instability does not cross at the "
                                   "command alone"))
        gm = (f"the smallest gain margin is {num(s['gain_margin'])} (broken {break_name(s['gain_margin_at'])}, at "
              f"{num(s['phase_crossover_rad_s'])} rad/s); Ḡ = {chk['gbar']:.4g} times it is {num(prod)}, "
              + versus)
    return head + ["", f"At Ḡ = {chk['gbar']:.4g}, {gm}; {pm}. See `bode.png` and `stability.png` (|S|, |T| of "
                   f"the break with the smallest gain margin)."]


def _md_noise(r):
    lines = [
        "## Noise paths", "",
        f"Linear transfer from sensor noise n to the command u* and to the error e (axis {_first_axis(r)}), per "
        "filter placement (the TSM term drops out), and the standard deviation each predicts for white noise of "
        "the sensor's variance" + (" on every axis" if len(r["operating_point"].get("axes", [])) > 1 else "") +
        ", beside Monte-Carlo estimates of the nonlinear loop at hover (the second half of 2 s "
        "runs): with the TSM term off (what the linear model describes) and with it on (the placement's gains).",
        "",
    ]
    lines += markdown_table(
        ["placement", "predicted std u* (mT/m)", "MC, TSM off", "MC, TSM on", "predicted std e (mm)", "MC, TSM off",
         "MC, TSM on"],
        [[p, *(f"{d[k] * 1e3:.4g}" for k in ("predicted_std_u", "monte_carlo_tdc_std_u", "monte_carlo_std_u",
                                               "predicted_std_e", "monte_carlo_tdc_std_e", "monte_carlo_std_e"))]
         for p, d in r["noise_paths"].items()])
    lines += ["", f"Ranking by std u*, linear: {', '.join(r['noise_ranking_predicted'])}; Monte-Carlo with the "
              f"TSM off: {', '.join(r['noise_ranking_monte_carlo_tdc'])}; with the TSM on: "
              f"{', '.join(r['noise_ranking_monte_carlo'])}. " + _ranking_verdict(r)
              + "the TSM term, whose gain |x|^(γ-1) grows without bound near the manifold, is what the linear "
              "model cannot see."]
    return lines


def _first_axis(r):
    return (r["operating_point"].get("axes") or ["0"])[0]


def _ranking_verdict(r):
    """Whether the linear prediction ranks the placements as the TSM-off Monte-Carlo runs do, said only of
    the placements it predicts a finite std for."""
    paths = r["noise_paths"]
    infinite = [p for p, d in paths.items() if not np.isfinite(d["predicted_std_u"])]
    if infinite:
        finite = [p for p in r["noise_ranking_monte_carlo_tdc"] if p not in infinite]
        same = [p for p in r["noise_ranking_predicted"] if p not in infinite] == finite
        return (f"The linear model predicts no finite std for {', '.join(infinite)} (a mode of its noise path "
                "does not decay), so it cannot rank " + ("that placement" if len(infinite) == 1 else "those") +
                "; the others it ranks " + ("as" if same else "differently from") + " the TSM-off runs; ")
    if r["noise_ranking_predicted"] == r["noise_ranking_monte_carlo_tdc"]:
        return "With the TSM off the linear prediction ranks the placements as the Monte-Carlo runs do; "
    return "Even with the TSM off the linear prediction ranks the placements differently from the Monte-Carlo runs; "
