"""Benchmark: the README's expensive numbers, recomputed and set beside what README.md says.

The claims too slow for CI (``tests/studies/test_readme_analysis.py`` checks the cheap ones):

* ``tune`` judged on the held-out seeds: the tuned gains, p95 peak, chattering and wall contact against
  Fig. 3-12b, the same with ``--tv-bound 25``, and the seed-easiness claim (the same gains on seeds
  1000-1199 and 2000-2999);
* the three-axis ``analyze`` row of "Beyond the thesis's cases";
* the critical Ḡ across flow speeds (a table; the README quotes its two ends);
* the wall times of the command table (each command run as the table shows it, in a temporary folder);
* the disturbance observer's goal table (``benchmarks/observer_goals.py`` on its held-out seeds).

"README says" is read out of README.md with regular expressions; a number agrees when the measured value,
rounded to the digits the README prints, equals it, and a time when it lies within ``--time-factor`` of it.
Prints one table ``claim | README says | measured | agrees`` and exits with status 1 if any disagree.

Run:  python benchmarks/readme_numbers.py [--quick] [--only GROUP ...] [--time-factor 1.5]
"""

import argparse
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import mrcontrol as mr
import mrcontrol.studies.analysis_report as an
import mrcontrol.studies.linear_analysis as la
from mrcontrol._format import as_printed
from mrcontrol._format import parse_number as to_float
from mrcontrol.presets import NOISE_CASE
from mrcontrol.studies.sweep import run_members, sweep
from mrcontrol.studies.tune import evaluate_gains, tune
from mrcontrol.toml_text import scenario_toml

README = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
NUM = r"([−+-]?\d+(?:\.\d+)?(?:e[−+-]?\d+)?)"
FLOW_MEANS = (0.0, 0.025, 0.045, 0.075, 0.1)
GROUPS = ("tune", "analyze-3d", "flow", "times", "observer")


# --- reading the README -------------------------------------------------------------------------------

def section(title):
    """The README's ``## title`` section, up to the next ``## `` heading."""
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## )", README, re.S | re.M)
    if not m:
        raise SystemExit(f"README.md has no section '## {title}'")
    return m.group(1)


def quote(pattern, text):
    """The groups of ``pattern`` (spaces match any whitespace) in ``text``; exits if it is not there."""
    m = re.search(pattern.replace(" ", r"\s+"), text)
    if not m:
        raise SystemExit(f"README.md no longer matches {pattern!r}: update the pattern or the README")
    return m.groups()


def four(value):
    """``value`` to 4 significant digits, trailing zeros kept (a whole number as it is)."""
    if float(value).is_integer() and abs(value) < 1e4:
        return str(int(value))
    return format(value, "#.4g").rstrip(".")


def printed_equal(value, text):
    """``value`` rounded to the digits ``text`` prints equals it."""
    return bool(np.isclose(as_printed(value, text), to_float(text), rtol=1e-12, atol=0))


# --- the table ----------------------------------------------------------------------------------------

class Claims:
    """Rows ``(claim, README says, measured, agrees)``."""

    def __init__(self, time_factor):
        self.rows, self.time_factor = [], time_factor

    def number(self, claim, text, value, unit=""):
        self.rows.append((claim, f"{text}{unit}", f"{four(value)}{unit}", printed_equal(value, text)))

    def same(self, claim, text, value):
        self.rows.append((claim, str(text), str(value), str(text) == str(value)))

    def seconds(self, claim, text, value):
        ratio = value / to_float(text)
        self.rows.append((claim, f"{text} s", f"{four(value)} s ({four(ratio)}x)",
                          1 / self.time_factor <= ratio <= self.time_factor))

    def print(self):
        widths = [max(len(str(r[i])) for r in self.rows + [("claim", "README says", "measured", "agrees")])
                  for i in range(3)]
        print(f"| {'claim':<{widths[0]}} | {'README says':<{widths[1]}} | {'measured':<{widths[2]}} | agrees |")
        print(f"|{'-' * (widths[0] + 2)}|{'-' * (widths[1] + 2)}|{'-' * (widths[2] + 2)}|--------|")
        for claim, says, measured, ok in self.rows:
            print(f"| {claim:<{widths[0]}} | {says:<{widths[1]}} | {measured:<{widths[2]}} | "
                  f"{'yes' if ok else '**NO**':<6} |")
        return sum(not r[3] for r in self.rows)


# --- tune ---------------------------------------------------------------------------------------------

TUNING = section("Sweeps, tuning and speed")
GAINS = (r"it finds Ḡ = {n}, K_tsm = {n}, γ = {n}, λ = {n}, K_d = {n}, K_p = {n} \(ζ = {n}, ω_n = {n} rad/s\)"
         .format(n=NUM))
HELD = (r"p95 peak {n} mm against {n} mm for Fig\. 3-12b, median TV {n} against {n} T/m, wall contact in {n} % "
        r"of the seeds against {n} %: the {n} % wall goal is not met").format(n=NUM)
TV = (r"Allowing {n} T/m \(`--tv-bound {n}`\) meets it: p95 peak {n} mm, wall contact {n} %, median TV {n} T/m "
      r"\({n}× Fig\. 3-12b's\)").format(n=NUM)
EASY = (r"The default held-out set is (\d+) seeds, not (\d+), because seeds (\d+)–(\d+) happen to be easy "
        r"\({n} % contact for the same gains, {n} % on seeds (\d+)–(\d+)\)").format(n=NUM)
BEYOND_TUNE = r"held-out wall contact {n} % at Fig\. 3-12b's chattering, {n} % at {n} T/m".format(n=NUM)
GAIN_KEYS = ("Gbar", "Ktsm", "gamma", "lam", "Kd", "Kp")
#: The numbers of HELD in order: (claim, unit, value from the tuned validation v, Fig. 3-12b's b, the result r)
HELD_VALUES = [
    ("p95 peak, tuned", " mm", lambda v, b, r: v["p95_peak_abs_error_mm"]),
    ("p95 peak, Fig. 3-12b", " mm", lambda v, b, r: b["p95_peak_abs_error_mm"]),
    ("median TV, tuned", " T/m", lambda v, b, r: v["median_u_total_variation"]),
    ("median TV, Fig. 3-12b", " T/m", lambda v, b, r: b["median_u_total_variation"]),
    ("wall contact, tuned", " %", lambda v, b, r: 100 * v["wall_contact_fraction"]),
    ("wall contact, Fig. 3-12b", " %", lambda v, b, r: 100 * b["wall_contact_fraction"]),
    ("wall goal", " %", lambda v, b, r: 100 * r["wall_goal"]),
]


def check_tune(c):
    """The default ``tune`` and ``--tv-bound``: gains, held-out numbers and the Beyond row."""
    scenario = mr.Scenario().updated(NOISE_CASE)
    r = tune(scenario, progress=False)
    texts = quote(GAINS, TUNING)
    for key, text in zip(GAIN_KEYS, texts):
        c.number(f"tune: tuned {key}", text, r["gains"][f"controller.{key}"])
    c.number("tune: tuned zeta", texts[6], r["dynamics"]["damping_ratio"])
    c.number("tune: tuned omega_n", texts[7], r["dynamics"]["natural_frequency_rad_s"], " rad/s")
    v = r["validation"]
    b = v["references"]["Fig. 3-12b"]
    for (claim, unit, value), text in zip(HELD_VALUES, quote(HELD, TUNING)):
        c.number(f"tune held-out: {claim}", text, value(v, b, r), unit)
    c.same("tune held-out: wall goal met", "no", "yes" if v["meets_wall_goal"] else "no")
    c.number("tune: held-out seeds", quote(EASY, TUNING)[0], len(v["seeds"]))
    tv_claims(c, scenario)
    easy_claims(c, scenario, r["gains"])
    beyond = quote(BEYOND_TUNE, section("Beyond the thesis's cases"))
    c.number("Beyond, tune: wall contact", beyond[0], 100 * v["wall_contact_fraction"], " %")


def tv_claims(c, scenario):
    """``tune --tv-bound 25``: its held-out numbers, and the Beyond row's wall contact."""
    texts = quote(TV, TUNING)
    bound = to_float(texts[1])
    c.same("tune --tv-bound: the bound (T/m)", texts[0], texts[1])
    r = tune(scenario, tv_bound=bound, progress=False)
    v = r["validation"]
    b = v["references"]["Fig. 3-12b"]
    c.number("tune --tv-bound: p95 peak", texts[2], v["p95_peak_abs_error_mm"], " mm")
    c.number("tune --tv-bound: wall contact", texts[3], 100 * v["wall_contact_fraction"], " %")
    c.number("tune --tv-bound: median TV", texts[4], v["median_u_total_variation"], " T/m")
    c.number("tune --tv-bound: TV / Fig. 3-12b's", texts[5],
             v["median_u_total_variation"] / b["median_u_total_variation"], "x")
    c.same("tune --tv-bound: wall goal met", "yes", "yes" if v["meets_wall_goal"] else "no")
    beyond = quote(BEYOND_TUNE, section("Beyond the thesis's cases"))
    c.number("Beyond, tune --tv-bound: wall contact", beyond[1], 100 * v["wall_contact_fraction"], " %")
    c.number("Beyond, tune --tv-bound: the bound (T/m)", beyond[2], bound)


def easy_claims(c, scenario, gains):
    """The default tune's gains on the 'easy' seeds and on a later block of seeds."""
    t = quote(EASY, TUNING)
    easy = range(int(t[2]), int(t[3]) + 1)
    later = range(int(t[6]), int(t[7]) + 1)
    c.number("seeds: the easy block's size", t[1], len(easy))
    m_easy, m_later = (evaluate_gains(scenario, [gains], list(seeds))[0] for seeds in (easy, later))
    c.number(f"seeds: wall contact on {easy[0]}-{easy[-1]}", t[4], 100 * m_easy["wall_contact_fraction"], " %")
    c.number(f"seeds: wall contact on {later[0]}-{later[-1]}", t[5], 100 * m_later["wall_contact_fraction"], " %")


# --- the three-axis analyze ---------------------------------------------------------------------------

BEYOND = section("Beyond the thesis's cases")
THREE_AXIS = r"a vessel along \((\d+), (\d+), (\d+)\) through the origin, per-axis limit (\d+) mT/m"
THREE_AXIS_ROW = (r"trim {n}, {n}, {n} mT/m \(the hand force balance to (\d+) digits\); smallest GM {n} across the "
                  r"vessel \(along: {n}, per axis {n} / {n} / {n}\); critical Ḡ {n} linear, {n} nonlinear; {n} s"
                  ).format(n=NUM)


def three_axis_scenario():
    """The row's scenario: x, y, z; a straight vessel through the origin; the per-axis limit; Fig. 3-5b gains."""
    *direction, u_max = (float(v) for v in quote(THREE_AXIS, BEYOND))
    unit = np.array(direction) / np.linalg.norm(direction)
    end = (10e-3 * unit).tolist()
    return mr.scenario_from_dict({
        "simulation": {"duration": 2.0, "axes": ["x", "y", "z"]},
        "trajectory": {"start": [0.0, 0.0, 0.0],
                       "segments": [{"to": end, "duration": 1.5}, {"to": end, "duration": 0.5}]},
        "vessel": {"direction": direction}, "actuator": {"u_max": u_max * 1e-3, "limit": "per-axis"}})


def check_analyze_3d(c):
    t = quote(THREE_AXIS_ROW, BEYOND)
    r = an.analyze(three_axis_scenario(), progress=False)
    op = r["operating_point"]
    digits = int(t[3])
    for axis, text, found, hand in zip("xyz", t[:3], op["trim_command_found"], op["trim_command_hand"]):
        c.number(f"3-axis analyze: trim {axis}", text, found * 1e3, " mT/m")
        c.same(f"3-axis analyze: trim {axis} = hand, {digits} digits", f"{found * 1e3:.{digits}g}",
               f"{hand * 1e3:.{digits}g}")
    m = r["margins"]
    small = m["smallest"]
    c.number("3-axis analyze: smallest GM", t[4], small["gain_margin"])
    c.same("3-axis analyze: smallest GM at", "across", small["gain_margin_at"].split()[0])
    c.number("3-axis analyze: GM along", t[5], m["vessel_frame"]["along"]["gain_margin"])
    for axis, text in zip("xyz", t[6:9]):
        c.number(f"3-axis analyze: GM axis {axis}", text, m["axes"][axis]["gain_margin"])
    c.number("3-axis analyze: critical Gbar, linear", t[9], r["gbar_critical"]["delayed"])
    c.number("3-axis analyze: critical Gbar, nonlinear", t[10], r["gbar_critical_nonlinear"]["delayed"])


# --- the Ḡ limit across flow speeds -------------------------------------------------------------------

FLOW = r"rises from {n} in still blood to {n} at {n} m/s".format(n=NUM)


def check_flow(c):
    """The critical Ḡ (delayed: linear and nonlinear; central: linear) at each flow mean, 1-D thesis loop."""
    rows = []
    for v in FLOW_MEANS:
        h = an._with(la.hover_scenario(mr.Scenario(), flow_speed=v), acceleration_estimate="delayed")
        delayed = la.gbar_critical(h)
        nonlinear = la.gbar_critical_nonlinear(h, an._NONLINEAR_GRID * delayed)[0]
        central = la.gbar_critical(an._with(h, acceleration_estimate="central"))
        rows.append((v, delayed, nonlinear, central))
    print("\ncritical Gbar across flow speeds (1-D thesis loop, constant flow down the vessel)")
    print("| flow mean (m/s) | delayed, linear | delayed, nonlinear | central, linear |\n|---|---|---|---|")
    for v, d, n, ce in rows:
        print(f"| {v:g} | {four(d)} | {four(n)} | {four(ce)} |")
    quoted = re.findall(r"^  \| {n} \| {n} \| {n} \| {n} \|$".format(n=NUM), section("Linear analysis"), re.M)
    c.same("flow: the README's table has a row per flow mean", len(FLOW_MEANS), len(quoted))
    for (v, d, n, ce), texts in zip(rows, quoted):
        for name, text, value in zip(("flow mean", "delayed", "nonlinear", "central"), texts, (v, d, n, ce)):
            c.number(f"flow table, {v:g} m/s: {name}", text, value)
    low, high, top = quote(FLOW, section("Linear analysis"))
    c.number("flow: critical Gbar at 0 m/s", low, rows[0][1])
    c.number("flow: the top speed", top, FLOW_MEANS[-1], " m/s")
    c.number(f"flow: critical Gbar at {FLOW_MEANS[-1]:g} m/s", high, rows[-1][1])
    c.same("flow: the limit rises with the flow", "yes", "yes" if np.all(np.diff([r[1] for r in rows]) > 0) else "no")


# --- command times --------------------------------------------------------------------------------------

QUICK = section("Quickstart")
ROW = r"\| `mrcontrol {cmd}` \| [^|\n]* \| {tail} \|"
TIME_ROWS = {
    "simulate": ("simulate FILE\\.toml --out DIR", r"{n} s \(the run itself {n} s\)"),
    "reproduce": (r"reproduce \[FIGURE \.\.\.\]", r"{n} s"),
    "compare-filters": (r"compare-filters \[FILE\.toml\] --seeds N --out DIR",
                        r"{n} s for (\d+) seeds × (\d+) placements"),
    "analyze": (r"analyze \[FILE\.toml\] --out DIR", r"{n} s \(1-D\), {n} s \(3-D\)"),
    "sweep": (r"sweep FILE\.toml --grid KEY=START:STOP:NUM \.\.\. --out DIR",
              r"(\d+) runs in {n} s \(the runs {n} s\)"),
    "tune": (r"tune \[FILE\.toml\] --out DIR", r"{n} s"),
}


def time_row(name):
    cmd, tail = TIME_ROWS[name]
    return quote(ROW.format(cmd=cmd, tail=tail.format(n=NUM)), QUICK)


def run_cli(args, cwd):
    """Wall time (s) of one ``mrcontrol`` command, which must exit 0."""
    exe = shutil.which("mrcontrol")
    cmd = ([exe] if exe else [sys.executable, "-m", "mrcontrol"]) + args
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"mrcontrol {' '.join(args)} failed ({done.returncode}): {done.stderr.strip()}")
    return wall


def sweep_runs(n):
    """The runs of an n-member sweep (noise on, one Ḡ per member) on a warm pool, as bench_batch.py times them."""
    base = mr.Scenario().updated({"sensor.noise": "uniform"})
    gbars = np.linspace(0.0005, 0.002, n).tolist()
    workers = os.cpu_count() or 1
    with ProcessPoolExecutor(max_workers=workers) as ex:
        list(ex.map(run_members, [[base] * 2] * workers))                 # start the workers before the clock
        t0 = time.perf_counter()
        sweep(base, {"controller.Gbar": gbars}, executor=ex, batch_size=-(-n // workers))
        return time.perf_counter() - t0


def check_times(c):
    with tempfile.TemporaryDirectory() as tmp:
        Path(tmp, "thesis.toml").write_text(scenario_toml(mr.Scenario()), encoding="utf-8")
        Path(tmp, "noise.toml").write_text(scenario_toml(mr.Scenario().updated({"sensor.noise": "uniform"})),
                                           encoding="utf-8")
        Path(tmp, "three.toml").write_text(scenario_toml(three_axis_scenario()), encoding="utf-8")
        sim, run = time_row("simulate")
        c.seconds("time: simulate", sim, run_cli(["simulate", "thesis.toml", "--out", "sim"], tmp))
        t0 = time.perf_counter()
        mr.simulate(mr.Scenario())
        c.seconds("time: simulate, the run itself", run, time.perf_counter() - t0)
        (rep,) = time_row("reproduce")
        c.seconds("time: reproduce", rep, run_cli(["reproduce", "--quiet", "--out", "rep"], tmp))
        cmp_s, seeds, _ = time_row("compare-filters")
        c.seconds(f"time: compare-filters, {seeds} seeds", cmp_s,
                  run_cli(["compare-filters", "--seeds", seeds, "--quiet", "--out", "cmp"], tmp))
        one, three = time_row("analyze")
        c.seconds("time: analyze (1-D)", one, run_cli(["analyze", "--quiet", "--out", "an1"], tmp))
        measured = run_cli(["analyze", "three.toml", "--quiet", "--out", "an3"], tmp)
        c.seconds("time: analyze (3-D)", three, measured)
        c.seconds("Beyond, 3-axis analyze: time", quote(THREE_AXIS_ROW, BEYOND)[11], measured)
        n, sw, runs = time_row("sweep")
        c.seconds(f"time: sweep, {n} runs", sw, run_cli(
            ["sweep", "noise.toml", "--grid", f"controller.Gbar=0.0005:0.002:{n}", "--quiet", "--out", "sw"], tmp))
        c.seconds(f"time: sweep, the {n} runs (warm pool)", runs, sweep_runs(int(n)))
        (tn,) = time_row("tune")
        measured = run_cli(["tune", "--quiet", "--out", "tune"], tmp)
        c.seconds("time: tune", tn, measured)
        (tn2,) = quote(r"`mrcontrol tune --out tune` \({n} s\)".format(n=NUM), TUNING)
        c.seconds("time: tune (Sweeps section)", tn2, measured)


def check_observer(c):
    """Every cell of the observer's goal table, from ``benchmarks/observer_goals.py`` on seeds 5000-5999."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("observer_goals", Path(__file__).with_name("observer_goals.py"))
    goals = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(goals)
    text = README.split("### The input-aware disturbance observer", 1)[1].split("\n\n| case |", 1)[1]
    table = text.split("\n\n", 1)[0].splitlines()[2:]            # the rows, up to the blank line after them
    rows = [[cell.strip() for cell in line.strip("|").split("|")] for line in table]
    measured = {(case.split(" (")[0], name): r for case, name, *r in
                goals._rows(goals._cases(False), list(range(5000, 6000)), _Quiet())}
    for case, name, p95, wall, tv, cut in rows:
        key = (case.split(" (")[0], name)
        if key not in measured:
            c.same(f"observer table: row {case} / {name}", "a row", "no such row")
            continue
        m_p95, m_wall, m_tv, m_cut = measured[key]
        c.number(f"observer {case} / {name}: p95", p95, m_p95, " mm")
        c.same(f"observer {case} / {name}: wall", wall, f"{m_wall:.1%}")
        c.number(f"observer {case} / {name}: median TV", tv, m_tv)
        c.number(f"observer {case} / {name}: TV cut", cut.removesuffix("x"), m_cut)


class _Quiet:
    """A progress bar that shows nothing."""

    def update(self, n=1):
        return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=GROUPS, default=list(GROUPS), help="claim groups (default: all)")
    ap.add_argument("--quick", action="store_true", help="leave out the command times (the slowest group)")
    ap.add_argument("--time-factor", type=float, default=1.5,
                    help="a time agrees when within this factor of the README's (default: %(default)s)")
    args = ap.parse_args(argv)
    groups = [g for g in args.only if not (args.quick and g == "times")]
    print(f"mrcontrol {mr.__version__}, numpy {np.__version__}, Python {platform.python_version()}, "
          f"{os.cpu_count()} cores; groups: {', '.join(groups)}")
    c = Claims(args.time_factor)
    t0 = time.perf_counter()
    checks = {"tune": check_tune, "analyze-3d": check_analyze_3d, "flow": check_flow, "times": check_times,
              "observer": check_observer}
    for group in groups:
        checks[group](c)
    print()
    bad = c.print()
    print(f"\n{len(c.rows)} claims, {bad} disagree; {four(time.perf_counter() - t0)} s")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
