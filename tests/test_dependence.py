"""Dependent sensors: the sandwich factor measured at calibration, and redundancy-aware choice."""

from __future__ import annotations

import numpy as np
import pytest

from chronoception.perception import (
    Calibration,
    OUKernel,
    calibrate,
    estimate_elapsed_time,
    nearest_frames,
)
from chronoception.worlds import sample_ou_frames

RATE_HZ = 20.0


def factor_world(
    duration_s: float, seed: int, m: int = 20, loading: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Sensors driven by one common OU factor plus their own OU parts: y_i = b f + e_i."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration_s * RATE_HZ) + 1) / RATE_HZ
    common = sample_ou_frames(OUKernel(rate=0.65, noise=0.0), t, 1, seed=rng)
    own = sample_ou_frames(OUKernel(rate=0.65, noise=0.2, scale=0.6), t, m, seed=rng)
    return t, loading * common + own


@pytest.fixture(scope="module")
def dependent_cal() -> Calibration:
    t, y = factor_world(300.0, 0)
    return calibrate(y, t, n_terms=1)


def coverage(
    cal: Calibration, tau: float, dependence: str, trials: int, seed0: int
) -> tuple[float, float]:
    hits, kappas = 0, []
    for s in range(trials):
        _, y = factor_world(tau, seed0 + s)
        est = estimate_elapsed_time(y[nearest_frames(len(y), 60)], cal, dependence=dependence)
        hits += est.interval95[0] <= tau <= est.interval95[1]
        kappas.append(est.inflation)
    return hits / trials, float(np.mean(kappas))


def test_sandwich_restores_coverage_for_dependent_sensors(dependent_cal: Calibration) -> None:
    """A common factor makes the independent-sensor posterior far too narrow; kappa fixes it.

    80 trials at each of 2 and 10 s: the binomial sd of a 95 % coverage over 160
    trials is 1.7 %, so [0.85, 0.99] is a wide margin for a calibrated interval
    and 0.70 a wide one for the overconfident model (measured ~0.5 while planning).
    """
    assert dependent_cal.score_windows is not None
    covs_auto, covs_ind = [], []
    for tau, seed0 in ((2.0, 1000), (10.0, 2000)):
        c_auto, kappa = coverage(dependent_cal, tau, "auto", 80, seed0)
        c_ind, _ = coverage(dependent_cal, tau, "independent", 80, seed0)
        assert kappa > 3.0
        covs_auto.append(c_auto)
        covs_ind.append(c_ind)
    assert 0.85 <= np.mean(covs_auto) <= 0.99, covs_auto
    assert np.mean(covs_ind) < 0.70, covs_ind


def test_independent_sensors_have_kappa_near_one() -> None:
    t = np.arange(6001) / RATE_HZ
    k = OUKernel(rate=0.65, noise=0.2)
    y = sample_ou_frames(k, t, 20, seed=5)
    cal = calibrate(y, t, n_terms=1)
    assert cal.score_windows is not None
    yy = sample_ou_frames(k, np.linspace(0, 5.0, 60), 20, seed=6)
    est = estimate_elapsed_time(yy, cal)
    # the variance ratio from >= 36 overlapping windows: 1 within sampling error
    assert est.inflation < 1.6


def test_redundancy_aware_choice_avoids_duplicates() -> None:
    """Eight copies of one sensor (tiny noise) and eight independent ones: choosing 4, the
    Fisher ranking takes copies (each looks most informative); the sandwich-greedy choice
    takes at most one copy, and estimates better."""
    rng = np.random.default_rng(3)
    t = np.arange(6001) / RATE_HZ

    def make(tt: np.ndarray, g: np.random.Generator) -> np.ndarray:
        base = sample_ou_frames(OUKernel(rate=0.65, noise=0.0), tt, 1, seed=g)
        copies = base + 0.02 * g.standard_normal((tt.size, 8))
        others = sample_ou_frames(OUKernel(rate=0.65, noise=0.1), tt, 8, seed=g)
        return np.hstack([copies, others])

    cal = calibrate(make(t, rng), t, n_terms=1)
    yy = make(np.arange(101) / RATE_HZ, rng)
    greedy = estimate_elapsed_time(yy, cal, sensors=4)
    fisher = estimate_elapsed_time(yy, cal, sensors=4, dependence="independent")
    assert np.sum(fisher.sensors < 8) >= 3
    assert np.sum(greedy.sensors < 8) <= 1
    errs = {"greedy": [], "fisher": []}
    for s in range(40):
        g = np.random.default_rng(100 + s)
        y = make(np.arange(101) / RATE_HZ, g)
        errs["greedy"].append(estimate_elapsed_time(y, cal, sensors=4).map - 5.0)
        errs["fisher"].append(
            estimate_elapsed_time(y, cal, sensors=4, dependence="independent").map - 5.0
        )
    rmse = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in errs.items()}
    assert rmse["greedy"] < rmse["fisher"], rmse


def test_score_windows_survive_json(dependent_cal: Calibration) -> None:
    back = Calibration.from_json(dependent_cal.to_json())
    assert back.score_windows is not None and dependent_cal.score_windows is not None
    np.testing.assert_allclose(back.score_windows.window_s, dependent_cal.score_windows.window_s)
    s = np.arange(back.n_sensors)
    assert back.score_windows.inflation(s, 5.0) == pytest.approx(
        dependent_cal.score_windows.inflation(s, 5.0), rel=1e-4
    )


def test_short_log_measures_nothing() -> None:
    t = np.arange(200) / RATE_HZ
    y = sample_ou_frames(OUKernel(rate=0.65, noise=0.2), t, 4, seed=1)
    assert calibrate(y, t, n_terms=1).score_windows is None
    assert (
        calibrate(
            np.arange(6001)[:, None] * 0.0
            + sample_ou_frames(
                OUKernel(rate=0.65, noise=0.2), np.arange(6001) / RATE_HZ, 1, seed=2
            ),
            np.arange(6001) / RATE_HZ,
            n_terms=1,
        ).score_windows
        is None
    )  # one sensor: nothing to correlate


def test_calibration_on_several_recordings() -> None:
    """concatenate_recordings: the runs are independent (the gap decorrelates the state),
    the gaps do not count as record, and no score window spans a break."""
    from chronoception.perception import concatenate_recordings

    k = OUKernel(rate=0.65, noise=0.2)
    t = np.arange(1201) / RATE_HZ
    recs = [(sample_ou_frames(k, t, 6, seed=s), t) for s in range(4)]
    y, tt = concatenate_recordings(recs)
    cal = calibrate(y, tt, n_terms=1)
    assert cal.duration_s == pytest.approx(4 * 60.0)
    assert cal.score_windows is not None
    assert abs(np.median(np.asarray(cal.kernel.term_rates[0])) / 0.65 - 1) < 0.15
    # the exact likelihood of the joined log (real timestamps) is the sum of the runs'
    from chronoception.perception import kalman

    def loglik(frames: np.ndarray, times: np.ndarray) -> float:
        out = np.empty((1, 1))
        kalman._sum_ou_loglik(
            np.ascontiguousarray(frames[:, :1].T),
            np.array([[0.65]]),
            np.array([[1.0]]),
            np.array([0.04]),
            np.array([1.0]),
            np.diff(times),
            out,
        )
        return float(out[0, 0])

    # equal up to the resolution of the shifted timestamps (~1e-10 s on 0.05 s gaps)
    assert loglik(y, tt) == pytest.approx(sum(loglik(f, tr) for f, tr in recs), rel=1e-8)
    with pytest.raises(ValueError, match="sensors"):
        concatenate_recordings(
            [(np.zeros((5, 2)), np.arange(5.0)), (np.zeros((5, 3)), np.arange(5.0))]
        )


@pytest.mark.filterwarnings("error")
def test_wide_sandwich_posterior_stays_in_the_search_range(dependent_cal: Calibration) -> None:
    """Three frames and a large kappa: a very wide posterior, still finite and inside the
    search range (it once overflowed when the grid ran past it)."""
    _, y = factor_world(1.0, 7)
    est = estimate_elapsed_time(y[nearest_frames(len(y), 3)], dependent_cal)
    assert est.inflation > 1.0
    assert np.all(np.isfinite(est.grid)) and np.isfinite(est.sd) and np.isfinite(est.mean)
    assert est.interval95[0] <= est.map <= est.interval95[1]


def _window_scores(seed: int, w: int = 120, m: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """Scores with a few common factors plus each sensor's own part, and informations."""
    rng = np.random.default_rng(seed)
    common = rng.normal(size=(w, 3)) @ rng.normal(size=(3, m))
    return common + rng.normal(size=(w, m)), rng.gamma(2.0, 1.0, size=(w, m))


def _exact_inflation(u: np.ndarray, info: np.ndarray, s: np.ndarray) -> float:
    """kappa(S) from every window: Var_w(sum_S u) / mean_w(sum_S I) (the definition)."""
    return max(
        1.0, float(np.var(u[:, s].sum(axis=1), ddof=1)) / float(info[:, s].sum(axis=1).mean())
    )


def _exact_select(u: np.ndarray, info: np.ndarray, k: int) -> np.ndarray:
    """The greedy choice computed from every window (the layout before the summary)."""
    uc = u - u.mean(axis=0)
    mean_i = info.mean(axis=0)
    chosen: list[int] = []
    total = np.zeros(u.shape[0])
    total_i = 0.0
    for _ in range(k):
        var = ((total[:, None] + uc) ** 2).sum(axis=0) / (u.shape[0] - 1)
        crit = var / (total_i + mean_i) ** 2
        crit[chosen] = np.inf
        j = int(np.argmin(crit))
        chosen.append(j)
        total += uc[:, j]
        total_i += mean_i[j]
    return np.sort(np.array(chosen))


def test_full_rank_summary_is_exact() -> None:
    """With every component kept, the summary gives the windows' kappa and greedy choice."""
    from chronoception.perception.dependence import ScoreWindows

    u, info = _window_scores(0)
    sw = ScoreWindows.from_windows([5.0], 60, [u], [info])  # 30 sensors: every component
    rng = np.random.default_rng(1)
    for size in (1, 4, 30):
        s = rng.choice(30, size, replace=False)
        assert sw.inflation(s, 5.0) == pytest.approx(_exact_inflation(u, info, s), rel=1e-10)
    np.testing.assert_array_equal(sw.select(np.arange(30), 6, 5.0), _exact_select(u, info, 6))


def test_low_rank_summary_keeps_kappa_and_the_diagonal() -> None:
    """Rank 3 of 29 (three common factors): every single sensor's kappa is exact (the
    diagonal is kept) and kappa of any set within 5 % (its sampling error over 120
    windows is ~13 %); the factor holds M x 3 numbers, not the 120 windows."""
    from chronoception.perception.dependence import ScoreWindows

    u, info = _window_scores(2)
    sw = ScoreWindows.from_windows([5.0], 60, [u], [info], max_rank=3)
    assert sw.score_factor[0].shape == (30, 3)
    for i in range(30):
        assert sw.inflation([i], 5.0) == pytest.approx(_exact_inflation(u, info, np.array([i])))
    rng = np.random.default_rng(3)
    for size in (2, 8, 30):
        s = rng.choice(30, size, replace=False)
        assert sw.inflation(s, 5.0) == pytest.approx(_exact_inflation(u, info, s), rel=0.05)


def test_file_before_the_summary_still_loads(dependent_cal: Calibration) -> None:
    """A calibration file that stored every window (the layout before the summary) loads,
    and its kappa and greedy choice are those of its windows."""
    assert dependent_cal.score_windows is not None
    u, info = _window_scores(4, w=80, m=dependent_cal.n_sensors)
    data = dependent_cal.to_dict()
    data["score_windows"] = {
        "window_s": [5.0],
        "n_frames": 60,
        "scores": [u.tolist()],
        "info": [info.tolist()],
    }
    old = Calibration.from_dict(data)
    assert old.score_windows is not None
    s = np.arange(dependent_cal.n_sensors)
    assert old.score_windows.inflation(s, 5.0) == pytest.approx(
        _exact_inflation(u, info, s), rel=1e-3
    )
    np.testing.assert_array_equal(old.score_windows.select(s, 5, 5.0), _exact_select(u, info, 5))
    # written again, it is the summary
    again = Calibration.from_json(old.to_json())
    assert again.to_dict()["score_windows"]["layout"] == "summary"


def test_malformed_summary_is_one_clear_error(dependent_cal: Calibration) -> None:
    data = dependent_cal.to_dict()
    data["score_windows"]["score_factor"][0]["float32_base64"] = "not base64!"
    with pytest.raises(ValueError, match="score_windows"):
        Calibration.from_dict(data)


def test_score_windows_are_the_same_on_any_number_of_threads(
    dependent_cal: Calibration,
) -> None:
    """The windows are scored on threads: the same bits on one thread or several."""
    from chronoception.perception.dependence import measure_score_windows

    t, y = factor_world(300.0, 0)
    cal = dependent_cal
    args = (y, t, cal.kernel, cal.mean, cal.included)
    one, three = (measure_score_windows(*args, n_jobs=n) for n in (1, 3))
    assert one is not None and three is not None and cal.score_windows is not None
    assert one.to_dict() == three.to_dict() == cal.score_windows.to_dict()
    np.testing.assert_array_equal(one.n_windows, three.n_windows)
    for a, b in zip(one.score_factor, three.score_factor, strict=True):
        np.testing.assert_array_equal(a, b)
