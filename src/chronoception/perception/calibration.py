"""Calibration: fit the kernel hyperparameters and means to frames with known timestamps.

Only lambda * Delta is identified from unlabelled frames (the likelihood of
paper eq. (2) depends on the kernel's rates and the spacing only through their
products), so perception is two steps: *calibrate* (lambda, sigma, a and the
mean of every sensor) on a log whose timestamps are known, then estimate elapsed
time on new frames with the calibration held fixed.

The fit maximises the *restricted* likelihood (REML) of each sensor: the unknown
mean is integrated out rather than plugged in.  Plain ML (or centring by the
sample mean) absorbs slow excursions into the mean and so biases lambda upward
by 20-40 % on 20 s of data; REML removes that bias.  The gradient (paper
eq. (3), label eq:Gderivates) comes from forward sensitivities of the Kalman
filter (:mod:`.reml`), so a fit is O(N) per evaluation.  The kernel is any
registered family (:data:`.kernel_families.KERNEL_FAMILIES`); its ``theta`` layout,
search box and starting points come from the kernel itself; ``kernel="auto"`` chooses
the family by BIC (:mod:`.kernel_choice`).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from threadpoolctl import threadpool_limits

from ..arrays import FloatArray, IntArray
from .calibration_log import (
    MIN_OBSERVED,
    Record,
    SensorFits,
    concatenate_recordings,
    no_sensor_left,
    standardise,
    usable_sensors,
    validate_timestamps,
)
from .calibration_result import CALIBRATION_FORMAT, Calibration
from .dependence import measure_score_windows
from .diagnostics import autocorrelation_check
from .kernel_families import KernelFamily, get_kernel_family
from .kernels import StateSpaceKernel
from .likelihood import as_frames
from .reml import (
    gls_mean,
    lag1_rate,
    log_parameter_covariance,
    maximise_reml,
)
from .sensor_screens import identifiability, mean_shift, unlike_shared
from .spacing import BREAK_FACTOR, frame_spacing, warn_if_uneven
from .threads import map_threads, n_threads

__all__ = [
    "CALIBRATION_FORMAT",
    "Calibration",
    "Calibrator",
    "calibrate",
    "concatenate_recordings",
]

#: shared mode: a sensor whose own kernel beats the shared one by a likelihood ratio
#: beyond the chi-square quantile at this level is excluded (hundreds of sensors: small)
SHARED_LR_ALPHA = 1e-4
#: shared mode: screen-and-refit rounds at most (they stop once the same sensors are kept)
SHARED_SCREEN_ROUNDS = 4
#: a log of at least twice this many frames runs the optimiser starts of a one-term
#: kernel on every q-th frame first (q = frames // COARSE_FRAMES; the OU terms are exact
#: at any spacing) and refines only the best of them on the whole log: a third of the
#: evaluations of running every start on the whole log, for the same optimum unless two
#: starts' optima swap order between the thinned and the whole log.  Kernels of several
#: terms run every start on the whole log: for them the orders did swap (a fast term
#: standing in for the observation noise on the thinned log; measured on the OU world,
#: 7 of 15 sensors fitted without noise).  0: every start on the whole log
COARSE_FRAMES = 2000


#: (kernel, stderr, interval95) in data units
_DataUnits = tuple[
    StateSpaceKernel, dict[str, FloatArray], dict[str, tuple[FloatArray, FloatArray]]
]


class Calibrator:
    """Restricted-maximum-likelihood calibration of a state-space kernel (scikit-learn style).

    Parameters
    ----------
    n_terms : int
        Number J of OU terms (1 = the paper's OU kernel), when ``kernel`` is None.
    shared : bool
        One kernel for all sensors (means stay per sensor) instead of one per sensor.
    n_starts : int
        Optimiser starts per fit (spread around the lag-1 autocorrelation rate).
    exclude_nonstationary : bool
        Exclude sensors flagged non-stationary (they are always reported).
    measure_dependence : bool
        Measure the scores of every sensor over windows of the log
        (:mod:`.dependence`), for the sandwich correction and redundancy-aware
        sensor choice at estimation.
    kernel : str or KernelFamily, optional
        Kernel family (``"ou"``, ``"ou2"``, ``"matern32"``, any name of
        :data:`.kernel_families.KERNEL_FAMILIES`); overrides ``n_terms``.
    n_jobs : int, optional
        Threads for the per-sensor fits (None: every core available); the result
        does not depend on it.

    Attributes
    ----------
    calibration_ : Calibration
        The result of :meth:`fit`; ``kernel_``, ``mean_``, ``stderr_`` and
        ``excluded_`` are shortcuts into it.
    """

    def __init__(
        self,
        n_terms: int = 1,
        shared: bool = False,
        n_starts: int = 3,
        exclude_nonstationary: bool = True,
        measure_dependence: bool = True,
        kernel: str | KernelFamily | None = None,
        n_jobs: int | None = None,
    ) -> None:
        self.n_terms = n_terms
        self.shared = shared
        self.n_starts = n_starts
        self.exclude_nonstationary = exclude_nonstationary
        self.measure_dependence = measure_dependence
        self.kernel = kernel
        self.n_jobs = n_jobs

    # -- scikit-learn style accessors ------------------------------------------
    @property
    def kernel_(self) -> StateSpaceKernel:
        return self.calibration_.kernel

    @property
    def mean_(self) -> FloatArray:
        return self.calibration_.mean

    @property
    def stderr_(self) -> dict[str, FloatArray]:
        return self.calibration_.stderr

    @property
    def excluded_(self) -> dict[int, str]:
        return self.calibration_.excluded

    def family(self) -> KernelFamily:
        """The kernel family fitted: ``kernel``, or ``n_terms`` OU terms."""
        if isinstance(self.kernel, KernelFamily):
            return self.kernel
        if self.kernel is not None:
            return get_kernel_family(self.kernel)
        if not isinstance(self.n_terms, int) or self.n_terms < 1:
            raise ValueError(f"'n_terms' must be a positive integer, got {self.n_terms!r}")
        return get_kernel_family("ou" if self.n_terms == 1 else f"ou{self.n_terms}")

    # -- fitting ---------------------------------------------------------------
    def fit(self, frames: ArrayLike, timestamps: ArrayLike) -> Calibrator:
        """Fit the kernel and means of every sensor (see :meth:`_fit`)."""
        # L-BFGS-B calls BLAS on vectors of 3-7 numbers; a multi-threaded BLAS spends
        # milliseconds per call waking its threads (measured: 30x slower on 2 cores).
        with threadpool_limits(limits=1, user_api="blas"):
            return self._fit(frames, timestamps)

    def _fit(self, frames: ArrayLike, timestamps: ArrayLike) -> Calibrator:
        """Fit the kernel and means of every sensor, in seven steps.

        1. validate and standardise every sensor (degenerate ones excluded);
        2. fit each sensor on its own (REML, :func:`.reml.maximise_reml`);
        3. per-sensor mode: screen each for a mean shift and an unidentified rate;
        4. shared mode: screen against the shared kernel, refit the kept ones, repeat;
        5. GLS means under the kernel each sensor is used with;
        6. back to data units, with standard errors and 95 % intervals;
        7. diagnostics (autocorrelation check, score windows).

        Parameters
        ----------
        frames : array [N, M]
            Sensor frames, NaN = missing.
        timestamps : array [N]
            Strictly increasing frame times in seconds (need not be evenly spaced).
        """
        template = self.family().template()
        if not isinstance(self.n_starts, int) or self.n_starts < 1:
            raise ValueError(f"'n_starts' must be a positive integer, got {self.n_starts!r}")
        self._threads = n_threads(self.n_jobs)
        rec, excluded = self._record(frames, timestamps, template)  # 1
        usable = usable_sensors(rec.y.shape[1], excluded)
        fits = self._own_fits(rec, usable)  # 2
        if self.shared:
            self._shared_fit(rec, fits, usable, excluded)  # 4
        else:
            self._screen_each(rec, fits, usable, excluded)  # 3
        kept = np.array([i for i in usable if i not in excluded], dtype=np.intp)
        if kept.size == 0:
            no_sensor_left(excluded)
        if not self.shared:
            fits.loglik = float(fits.own_ll[kept].sum())
        means, mean_var = self._gls_means(rec, fits, usable, self._threads)  # 5
        included = usable_sensors(rec.y.shape[1], excluded)
        for i in excluded:
            means[i] = rec.center[i]
        units = self._data_units(rec, fits, included, excluded)  # 6
        self._finish(rec, fits, kept, included, excluded, units, means, mean_var)  # 7
        return self

    def _record(
        self, frames: ArrayLike, timestamps: ArrayLike, template: StateSpaceKernel
    ) -> tuple[Record, dict[int, str]]:
        """Step 1: the validated, standardised log and the search box."""
        y = as_frames(frames, min_frames=MIN_OBSERVED)
        t = validate_timestamps(timestamps, y.shape[0])
        dts = np.ascontiguousarray(np.diff(t))
        med_dt = float(np.median(dts))
        # breaks between recordings (see concatenate_recordings) do not count as record
        duration = float(dts[dts <= BREAK_FACTOR * med_dt].sum())
        bounds = template.log_bounds(duration, float(np.min(dts)))
        center, spread, excluded = standardise(y, self.shared)
        z = (y - center) / spread
        rec = Record(y, t, dts, z, center, spread, duration, med_dt, template, bounds)
        q = y.shape[0] // COARSE_FRAMES if COARSE_FRAMES > 0 else 0
        if q >= 2:
            rec.coarse = (z[::q], np.ascontiguousarray(np.diff(t[::q])))
        return rec, excluded

    def _starts(self, template: StateSpaceKernel, rate0: float) -> list[FloatArray]:
        """Starting points: rates spread around ``rate0``, noise fractions 0.1-0.6."""
        spreads = [1.0, 1.0 / 3.0, 3.0, 0.1, 10.0][: max(1, self.n_starts)]
        noise_fracs = [0.3, 0.1, 0.6, 0.3, 0.3]
        return [
            template.start_theta(rate0 * s, nf) for s, nf in zip(spreads, noise_fracs, strict=False)
        ]

    def _fit_rows(
        self, rec: Record, rows: IntArray, *, with_cov: bool = True
    ) -> tuple[FloatArray, float, FloatArray]:
        """REML fit of one log-parameter vector shared by ``rows``: (theta, REML, covariance)."""
        objective = rec.objective(rows)
        rate0 = float(np.median([lag1_rate(rec.z[:, i], rec.med_dt) for i in rows]))
        lo, hi = rec.bounds[rec.template.rate_indices[0]]
        rate0 = min(max(rate0, math.exp(lo) * 2), math.exp(hi) / 2)
        starts = self._starts(rec.template, rate0)
        # a kernel of several terms runs every start on the whole log: at the thinned log's
        # spacing observation noise and a fast term look alike, and it ranked the two
        # basins the wrong way round (OU sensors fitted with no noise, twice their rate)
        single = len(rec.template.rate_indices) == 1
        coarse = rec.coarse_objective(rows) if len(starts) > 1 and single else None
        if coarse is not None:
            # every start on the thinned log, the best refined on the whole log
            starts = [maximise_reml(coarse, starts, rec.bounds)[0]]
        theta, ll = maximise_reml(objective, starts, rec.bounds)
        cov = log_parameter_covariance(objective, theta, rec.bounds) if with_cov else np.empty(0)
        return theta, ll, cov

    def _own_fits(self, rec: Record, usable: IntArray) -> SensorFits:
        """Step 2: every usable sensor fitted on its own."""
        m, npar = rec.y.shape[1], rec.template.n_parameters
        fits = SensorFits(
            log_params=np.full((m, npar), np.nan),
            cov=np.full((m, npar, npar), np.nan),
            own_params=np.full((m, npar), np.nan),
            own_ll=np.zeros(m),
        )

        def fit_one(i: int) -> tuple[FloatArray, float, FloatArray]:
            # shared mode uses the own fits only to screen: no covariance needed
            return self._fit_rows(rec, np.array([i], dtype=np.intp), with_cov=not self.shared)

        for i, (theta, ll, c) in zip(
            usable, map_threads(fit_one, usable, self._threads), strict=True
        ):
            fits.own_params[i], fits.own_ll[i] = theta, ll
            if not self.shared:
                fits.log_params[i], fits.cov[i] = theta, c
        return fits

    def _flag(self, excluded: dict[int, str], i: int, reason: str | None) -> None:
        if reason is not None and self.exclude_nonstationary:
            excluded[i] = reason

    def _screen_each(
        self, rec: Record, fits: SensorFits, usable: IntArray, excluded: dict[int, str]
    ) -> None:
        """Step 3 (per-sensor mode): a mean shift, else an unidentified slow rate
        (:mod:`.sensor_screens`)."""

        def screen(i: int) -> str | None:
            theta = fits.own_params[i]
            return mean_shift(rec, i, theta) or identifiability(
                rec, i, theta, fits.cov[i], float(fits.own_ll[i])
            )

        for i, reason in zip(usable, map_threads(screen, usable, self._threads), strict=True):
            self._flag(excluded, int(i), reason)

    def _shared_fit(
        self, rec: Record, fits: SensorFits, usable: IntArray, excluded: dict[int, str]
    ) -> None:
        """Step 4: a sensor is tested against the kernel it will be used with.

        Screen with a robust kernel first (the median of the sensors' own fits: a few
        bad sensors cannot drag it), then fit the kept sensors, test every sensor again
        against that fit, and repeat until the same sensors are kept.  Every round tests
        all of them, not only those kept so far: the median of several terms' own fits
        can be a poor kernel (identical OU sensors fitted with two terms: likelihood
        ratios 9-36 against the median, 0.3-9 against the fit), and a sensor it rejected
        is taken back once the fit says it belongs.
        """
        # scipy.stats takes ~0.5 s to import: only the shared mode needs it
        from scipy.stats import chi2

        lr_limit = float(chi2.isf(SHARED_LR_ALPHA, rec.template.n_parameters))
        theta = np.median(fits.own_params[usable], axis=0)
        cov = np.full((theta.size, theta.size), np.nan)
        flagged: dict[int, str] = {}
        for round_ in range(SHARED_SCREEN_ROUNDS):
            screened: dict[int, str] = {}
            for i in usable:
                reason = unlike_shared(rec, int(i), theta, float(fits.own_ll[i]), lr_limit)
                self._flag(screened, int(i), reason)
            if round_ > 0 and screened.keys() == flagged.keys():
                flagged = screened  # theta is already the fit of these sensors
                break
            flagged = screened
            kept = np.array([i for i in usable if i not in flagged], dtype=np.intp)
            if kept.size == 0:
                no_sensor_left({**excluded, **flagged})
            theta, fits.loglik, cov = self._fit_rows(rec, kept)
        excluded.update(flagged)
        fits.log_params[usable] = theta
        fits.cov[usable] = cov

    @staticmethod
    def _gls_means(
        rec: Record, fits: SensorFits, usable: IntArray, threads: int = 1
    ) -> tuple[FloatArray, FloatArray]:
        """Step 5: GLS means (data units) and their variances under each sensor's kernel."""
        m = rec.y.shape[1]
        means = np.zeros(m)
        mean_var = np.zeros(m)

        def one(i: int) -> tuple[float, float]:
            return gls_mean(rec.template, *rec.series(i), fits.log_params[i])

        for i, (mu, var_mu) in zip(usable, map_threads(one, usable, threads), strict=True):
            means[i] = rec.center[i] + rec.spread[i] * mu
            mean_var[i] = var_mu * rec.spread[i] ** 2
        return means, mean_var

    def _data_units(
        self, rec: Record, fits: SensorFits, included: IntArray, excluded: dict[int, str]
    ) -> _DataUnits:
        """Step 6: the kernel in data units (rates unchanged, amplitudes times the spread),
        delta-method standard errors and log-scale Wald 95 % intervals of every parameter.

        Excluded sensors carry the median of the included sensors' parameters.
        """
        template = rec.template
        fill = np.nanmedian(fits.log_params[included], axis=0)
        lp = np.where(np.isnan(fits.log_params), fill, fits.log_params)
        values = np.exp(lp)  # [M, P]
        amp = template.amplitude_mask
        values[:, amp] = values[:, amp] * rec.spread[:, None]
        diag = np.einsum("mpp->mp", fits.cov)
        se_log = np.sqrt(np.maximum(diag, 0.0))  # [M, P], NaN propagates
        se_log[np.isnan(diag)] = np.nan
        se_log[list(excluded)] = np.nan
        shared_values = values[int(included[0])]
        kernel = template.with_parameter_values(shared_values if self.shared else values.T)
        stderr: dict[str, FloatArray] = {}
        interval: dict[str, tuple[FloatArray, FloatArray]] = {}
        for name, idx in template.parameter_groups.items():
            val, se = values[:, idx].T, se_log[:, idx].T  # [J, M]
            if template.n_terms == 1 or name == "noise":
                val, se = val[0], se[0]
            stderr[name] = val * se
            # capped so an unidentified parameter gives a huge but finite interval
            w = np.exp(np.minimum(1.96 * se, 700.0))
            interval[name] = (val / w, val * w)
        return kernel, stderr, interval

    def _finish(
        self,
        rec: Record,
        fits: SensorFits,
        kept: IntArray,
        included: IntArray,
        excluded: dict[int, str],
        units: _DataUnits,
        means: FloatArray,
        mean_var: FloatArray,
    ) -> None:
        """Step 7: diagnostics and the fitted attributes."""
        kernel, stderr, interval = units
        y, t, spread = rec.y, rec.t, rec.spread
        m, npar = y.shape[1], rec.template.n_parameters
        # REML of the standardised data -> data units: Jacobian of the per-sensor scaling
        n_obs = (~np.isnan(y[:, kept])).sum(axis=0)
        loglik = fits.loglik - float(np.sum((n_obs - 1) * np.log(spread[kept])))
        self.calibration_ = Calibration(
            kernel=kernel,
            mean=means,
            n_sensors=m,
            included=included,
            excluded=excluded,
            stderr=stderr,
            interval95=interval,
            shared=self.shared,
            log_likelihood=loglik,
            n_frames=y.shape[0],
            duration_s=rec.duration,
            n_starts=self.n_starts,
            acf_check=autocorrelation_check(y, t, kernel, means, included, mean_var),
            score_windows=(
                measure_score_windows(y, t, kernel, means, included, n_jobs=self.n_jobs)
                if self.measure_dependence
                else None
            ),
            frame_spacing=frame_spacing(t),
        )
        self.n_parameters_ = int(kept.size * npar) if not self.shared else npar
        self.n_observations_ = int(n_obs.sum())
        #: per-sensor REML at each sensor's own fit (data units; NaN where not fitted)
        obs_all = (~np.isnan(y)).sum(axis=0)
        self.sensor_log_likelihood_ = np.where(
            np.isnan(fits.own_params[:, 0]), np.nan, fits.own_ll - (obs_all - 1) * np.log(spread)
        )
        self.sensor_observations_ = obs_all
        #: per-sensor REML under the kernel each kept sensor is used with (data units; NaN
        #: for the others), what the kernel choice compares on the sensors all candidates
        #: kept: each sensor's own fit, or in shared mode the shared kernel's
        used = np.full(m, np.nan)
        if self.shared:
            values, _ = rec.objective(kept)(fits.log_params[kept[0]])
            used[kept] = values - (n_obs - 1) * np.log(spread[kept])
        else:
            used[kept] = self.sensor_log_likelihood_[kept]
        self.sensor_log_likelihood_used_ = used


def calibrate(
    frames: ArrayLike,
    timestamps: ArrayLike,
    shared: bool = False,
    *,
    n_terms: int | str = "auto",
    kernel: str | KernelFamily | None = None,
    n_starts: int = 3,
    exclude_nonstationary: bool = True,
    measure_dependence: bool = True,
    n_jobs: int | None = None,
    commands: ArrayLike | None = None,
    lidar: tuple[float, float, float] | None = None,
    lidar_mount: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Calibration:
    """Fit the kernel (lambda, sigma, a) and mean of every sensor by REML (paper eq. (3)).

    Parameters
    ----------
    frames : array [N, M]
        Frames of M sensors, NaN = missing.
    timestamps : array [N]
        Frame times in seconds, strictly increasing.
    shared : bool
        Fit one (lambda, sigma, a) for all sensors (means stay per sensor).
    n_terms : int or "auto"
        Number of OU terms of the kernel (1: the paper's OU kernel), when
        ``kernel`` is not given.  ``"auto"`` (the default, as in ``chronoception
        calibrate``) is ``kernel="auto"``: one or two OU terms, chosen by BIC.
    kernel : str or KernelFamily, optional
        Kernel family: a name of :data:`.kernel_families.KERNEL_FAMILIES` (``"ou"``,
        ``"ou2"``, ``"matern32"``), ``"ouJ"``, a sum of term kinds
        (``"ou+matern32"``), or ``"auto"``: fit the families of
        :data:`.kernel_choice.AUTO_KERNELS` (one and two OU terms) and keep the one
        with the lower BIC (-2 REML + parameters x log observations); the comparison
        is kept in ``calibration.selection``.
    n_starts : int
        Optimiser starts per fit.
    exclude_nonstationary : bool
        Exclude sensors flagged as non-stationary (reported in ``excluded`` either way).
    measure_dependence : bool
        Measure how dependent the sensors are (window scores, :mod:`.dependence`)
        for the sandwich-corrected uncertainty and redundancy-aware sensor choice.
    n_jobs : int, optional
        Threads for the per-sensor fits (None: every core available); the result
        does not depend on it.
    commands : array [N, 2], optional
        The robot's velocity command at each frame (linear m/s, angular rad/s; its
        efference copy).  With ``lidar``, the scan-change model is fitted too
        (:func:`.scan_change.fit_efference_copy`, kept in ``calibration.scan_change``):
        the default estimate of frames that come with their commands.
    lidar : (float, float, float), optional
        (angle_min, angle_max, range_max) of the LIDAR's beams, the frames' columns.
    lidar_mount : (float, float, float)
        With ``lidar``: where the LIDAR sits on the base, (x forward, y left) in metres
        from its centre of rotation and its yaw in radians (ROS: the transform
        base_link -> the scans' frame); the commands move the base, the scans the LIDAR.
        Default: at the centre, facing forward.

    Returns
    -------
    Calibration
        ``kernel`` (scalars if ``shared``, else arrays [M]), ``mean`` [M],
        ``included``, ``excluded`` (with reasons), ``stderr`` and ``interval95``.

    Warns
    -----
    UnevenSpacingWarning
        When the log's frames are not evenly spaced in time (keyframes): the fit
        uses the timestamps and is exact, but the elapsed-time estimate assumes
        evenly spaced frames (see ``calibration.frame_spacing``).
    """
    options: dict[str, Any] = {
        "shared": shared,
        "n_starts": n_starts,
        "exclude_nonstationary": exclude_nonstationary,
        "measure_dependence": measure_dependence,
        "n_jobs": n_jobs,
    }
    scan_change_inputs = _scan_change_inputs(commands, lidar, lidar_mount)
    if scan_change_inputs is None:
        return _calibrate_kernel(frames, timestamps, n_terms, kernel, options)
    return _calibrate_beside_scan_change(
        frames, timestamps, scan_change_inputs, lidar_mount, n_terms, kernel, options
    )


def _scan_change_inputs(
    commands: ArrayLike | None,
    lidar: tuple[float, float, float] | None,
    lidar_mount: tuple[float, float, float],
) -> tuple[ArrayLike, tuple[float, float, float]] | None:
    """The commands and LIDAR of the scan-change model, checked; None: no such model."""
    if tuple(lidar_mount) != (0.0, 0.0, 0.0) and lidar is None:
        raise ValueError(
            "'lidar_mount' applies with 'commands' and 'lidar' (the scan-change model)"
        )
    if commands is None and lidar is None:
        return None
    if commands is None or lidar is None:
        raise ValueError(
            "the efference-copy model needs both 'commands' [N, 2] and 'lidar' "
            "(angle_min, angle_max, range_max)"
        )
    return commands, lidar


def _calibrate_beside_scan_change(
    frames: ArrayLike,
    timestamps: ArrayLike,
    scan_change_inputs: tuple[ArrayLike, tuple[float, float, float]],
    lidar_mount: tuple[float, float, float],
    n_terms: int | str,
    kernel: str | KernelFamily | None,
    options: dict[str, Any],
) -> Calibration:
    """The kernel's calibration with the scan-change model (efference copy) fitted beside it."""
    from .scan_change import fit_efference_copy

    commands, lidar = scan_change_inputs
    # the two models are independent: the scan-change fit runs in a thread beside the
    # kernel's (both compiled without the GIL; each keeps the other's idle core busy);
    # BLAS held to one thread around both (threadpoolctl's limit is process-wide)
    with threadpool_limits(limits=1, user_api="blas"), ThreadPoolExecutor(1) as pool:
        scan_change = pool.submit(
            fit_efference_copy,
            frames,
            timestamps,
            commands,
            lidar,
            lidar_mount=lidar_mount,
            n_jobs=options["n_jobs"],
        )
        cal = _calibrate_kernel(frames, timestamps, n_terms, kernel, options)
        cal.scan_change = scan_change.result()
    return cal


def _calibrate_kernel(
    frames: ArrayLike,
    timestamps: ArrayLike,
    n_terms: int | str,
    kernel: str | KernelFamily | None,
    options: dict[str, Any],
) -> Calibration:
    """The kernel's calibration: the family asked for, or the one chosen by BIC ("auto")."""
    # kernel_choice fits its candidates with Calibrator: imported here, not at the top
    from .kernel_choice import calibrate_by_bic

    if isinstance(n_terms, str):
        if n_terms != "auto":
            raise ValueError(f"'n_terms' must be a positive integer or 'auto', got {n_terms!r}")
        kernel, n_terms = ("auto" if kernel is None else kernel), 1
    if isinstance(kernel, str) and kernel.strip().lower() == "auto":
        return calibrate_by_bic(frames, timestamps, options)
    est = Calibrator(n_terms=n_terms, kernel=kernel, **options)
    cal = est.fit(frames, timestamps).calibration_
    warn_if_uneven(cal.frame_spacing, "the calibration log's frames")
    return cal
