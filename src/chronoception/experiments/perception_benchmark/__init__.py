"""A perception benchmark over many worlds: does perceived time hold where it was not tuned?

The robot study (:mod:`.worlds_study`) measures the estimator in the one world it was
tuned in.  This benchmark measures it where users' robots differ: room size and
clutter, number and speed of the moving obstacles, the robot's behaviour (wandering,
turning in place, stop-and-go, wall-following), its speed, beam noise and dropouts -
plus the synthetic OU world, the paper's own model of the data.

Protocol, the same for every variant and estimator:

* **Calibration**: ``calibration_runs`` recordings of ``calibration_s`` each, after a
  warm-up of ``warmup_s`` (a world just reset changes faster than one that has been
  running), with timestamps and, for the robot, its velocity commands.
* **Test**: ``test_runs`` *new* recordings (seeds no calibration used; variants whose
  layout is drawn per run get new rooms too), ``test_run_s`` each after the warm-up.
  From each, windows of every interval (2-30 s) are cut, evenly spread (as few
  overlaps as the recording allows), ``windows // test_runs`` per run; an estimator sees
  the N = ``n_frames`` real frames nearest an even grid of the window (and the commands
  at those frames), never timestamps or the number of frames recorded (only the
  counting clock, the reference that *is* a clock, reads that).
* **Matched**: each variant is calibrated on its own recordings and tested on its own
  new runs.  **Held-out** (``transfers``): calibrated on one variant, tested on the new
  runs of another that no calibration saw - the same windows as that variant's matched
  rows, so the two sit side by side.
* **Statistics** per (test variant, calibration, estimator, interval): mean and median
  relative error, CV, 95 % coverage and the mean relative width of the interval, each
  with a standard error from a bootstrap over *runs* (the windows of one run are
  dependent: they share its room, paths and how busy it is); the coverage is also read
  by its binomial standard error (:func:`coverage_summary`: pooled over the matched
  worlds per interval, and the held-out cells below their floor).

Everything is seeded (one ``seed``; every recording's seed derives from it, the
variant's name, its role and index) and deterministic.  ``cache_dir`` keeps the
recordings (npz) and fitted models, so that estimators can be compared without
simulating again; a cached and an uncached run give identical rows.

:func:`run_perception_benchmark` returns data only (:class:`BenchmarkResult`: summary
rows, the estimate of every window); :func:`benchmark_figure` draws it.
"""

from __future__ import annotations

# each module's ``__all__`` is the one list of its public names; the package re-exports
# them whole
from .coverage import *
from .estimators import *
from .files import *
from .run import *
from .suite import *
