"""Every size and count limit of mrcontrol, in one place.

Each limit bounds something a user chooses (a count of seeds, members, workers, generations, the bytes
of a file) so that no input makes a command hang, fill the memory or fork without end. A value past its
limit is refused with a :class:`~mrcontrol.errors.ParameterError` that names the value and the limit,
never cut down to the limit in silence. Every command and every public function that takes such a count
imports its limit from here.
"""

__all__ = [
    "MAX_SEED", "MAX_SEEDS", "MAX_MEMBERS", "MAX_BATCH_BYTES", "MAX_STEPS", "MAX_SUBSTEPS",
    "MIN_SAMPLE_TIME", "MAX_SAMPLE_TIME", "MAX_WORKERS", "MAX_MAXITER", "MAX_POPSIZE", "MAX_SEARCH_SEED",
    "MAX_BUDGET", "MAX_CAPS", "MIN_HELD_OUT", "MAX_FLOW_SPEEDS", "MAX_SCENARIO_BYTES", "MAX_KEY_PARTS",
    "MAX_POSITION", "MIN_SEGMENT_DURATION", "MAX_SEGMENT_DURATION", "MIN_DENSITY", "MAX_DENSITY",
    "MIN_VISCOSITY", "MAX_VISCOSITY", "MAX_FLOW_FREQUENCY",
]

#: The largest noise seed (``simulation.seed``): numpy's generators take any non-negative int; this is
#: the largest a TOML integer holds.
MAX_SEED = 2**63 - 1

#: Most noise seeds one study runs per setting (``analyze``, ``tune``, ``compare-filters``, ``reproduce``),
#: a count or a list: they resolve a 1 % rate to about ±0.06 %, and ``compare-filters``'s 7 placements
#: then run 7 × 10^5 members, as many as :data:`MAX_MEMBERS` allows one sweep. (A sweep's seeds are bounded
#: by :data:`MAX_MEMBERS` alone.)
MAX_SEEDS = 10**5

#: At most this many members (grid points × seeds) per sweep: about 20 minutes of 5 s runs on 2 cores.
MAX_MEMBERS = 10**6

#: At most this many bytes for the batches that run at once (the runner's arrays, estimated).
MAX_BATCH_BYTES = 4 * 2**30

#: Bounds of ``simulation.sample_time`` (s): a microsecond to a second.
MIN_SAMPLE_TIME, MAX_SAMPLE_TIME = 1e-6, 1.0

#: Most controller periods in one run (``duration / sample_time``): 2000 s at the thesis's 2 ms.
MAX_STEPS = 10**6

#: Most RK4 sub-steps per period; 3 already meet 1e-9 m over the thesis run (``tests/blocks/test_plant.py``).
MAX_SUBSTEPS = 100

#: Most worker processes of one sweep.
MAX_WORKERS = 64

#: Most generations of the gain search (``tune --maxiter``; 0 evaluates the first population only):
#: ``scipy.optimize.differential_evolution``'s own default, 40 times ``tune``'s. The default search of 60
#: candidates on 20 seeds then runs 1.2 million members, about a sweep's :data:`MAX_MEMBERS`.
MAX_MAXITER = 1000

#: Most population multiplier of the gain search (``tune(popsize=...)``; the population is ``popsize``
#: × the searched keys): about 7 times scipy's default of 15.
MAX_POPSIZE = 100

#: The largest random seed of the gain search (``tune(seed=...)``, ``frontier(seed=...)`` plus its caps):
#: ``numpy.random.RandomState``'s, which ``differential_evolution`` seeds.
MAX_SEARCH_SEED = 2**32 - 1

#: Most candidate sets per placement and cap of ``compare-filters --frontier --budget``: about 290
#: generations of a 7-key search, within :data:`MAX_MAXITER`; 50 times the default of 200 (4.5 minutes).
MAX_BUDGET = 10**4

#: Most caps of one frontier (``frontier(caps=...)``, one search per cap and placement; the default has 4).
MAX_CAPS = 100

#: Fewest held-out seeds of a frontier (``--held-out-seeds``): a 1 % wall rate is then resolved to
#: about ±0.7 %.
MIN_HELD_OUT = 200

#: Most flow speeds of the Ḡ-limit sweep of ``analyze(flow_speeds=...)`` (each is a search; the default has 5).
MAX_FLOW_SPEEDS = 100

#: The largest scenario file read (bytes): a complete scenario is about 6 kB.
MAX_SCENARIO_BYTES = 2**20

#: Most parts of one dotted key or table name in a scenario file (``a.b.c`` has 3; a scenario needs 3):
#: tomllib's time grows with the square of the parts, so a long one would take hours to read.
MAX_KEY_PARTS = 32

#: The largest size of a position coordinate and of a length, m: ``trajectory.start``, each
#: ``trajectory.segments[i].to`` and ``vessel.point`` lie in [-1, 1], and ``vessel.radius`` and
#: ``sensor.amplitude`` are at most 1. The bead moves inside a patient in a scanner's bore, well within
#: a metre of its centre; far beyond it the float spacing swallows the vessel (at 1e300 m, p_d - p is 0
#: whatever the error), while at 1 m it is 2.2e-16 m, 1e-9 of the thinnest bead.
MAX_POSITION = 1.0

#: Bounds of a trajectory segment's duration (``trajectory.segments[i].duration``), s: the shortest sample
#: time to the longest run (MAX_STEPS periods of MAX_SAMPLE_TIME). Outside them the quintic's 1/T⁵
#: under- or overflows.
MIN_SEGMENT_DURATION, MAX_SEGMENT_DURATION = MIN_SAMPLE_TIME, MAX_STEPS * MAX_SAMPLE_TIME

#: Bounds of a density (``bead.density``, ``blood.density``), kg/m³: from below a thin gas (air is 1.2)
#: to past the densest element (osmium, 22 590). Below them the bead's mass or the drag's Reynolds
#: factor underflows to 0 (a division by zero, or a NaN drag at rest).
MIN_DENSITY, MAX_DENSITY = 1e-3, 1e5

#: Bounds of ``blood.viscosity``, Pa·s: from below any gas (air is 1.8e-5) to tar (blood is 3e-3 to
#: 5e-3). Below them the drag's Reynolds factor √(2 ρ_f r / η) overflows and the drag at rest is NaN.
MIN_VISCOSITY, MAX_VISCOSITY = 1e-6, 1e6

#: The highest ``blood.flow.frequency``, Hz: the Nyquist frequency of the shortest sample time. A
#: scenario's own limit is lower, 1 / (2 simulation.sample_time): the plant holds the flow over each
#: period, so a faster sine would alias to another flow (at exactly 1/(2L) it is 0 at every sample).
MAX_FLOW_FREQUENCY = 0.5 / MIN_SAMPLE_TIME
