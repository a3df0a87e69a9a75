"""The scan-change model: exact latent-gap posterior, calibrated under its own model,
parameters recovered, and elapsed time on the simulated robot."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad

from chronoception.perception.motion import command_arc
from chronoception.perception.scan_change import (
    ChangeModel,
    MotionNoise,
    ScanChangeCalibration,
    ScanChangeCalibrator,
    ScanFeatures,
    estimate_elapsed_time_from_scans,
    estimate_from_features,
    gap_log_likelihood,
)
from chronoception.perception.scan_change.fitting import _fit_change, _fit_motion_noise
from chronoception.perception.scan_change.posterior import _latent_gap_posterior
from chronoception.perception.scan_matching import BeamGeometry

NOISE = MotionNoise(
    gain_v=0.97,
    gain_w=1.02,
    matcher_scale=1.0,
    b_diag=(1e-5, 1e-5, 1e-4),
    c_diag=(2e-4, 1e-3, 5e-2),
    nu=5.0,
)
GEOMETRY = BeamGeometry.from_angles(2 * math.pi * np.arange(360) / 360)


def synthetic(
    rng: np.random.Generator,
    gaps: np.ndarray,
    noise: MotionNoise = NOISE,
    change: ChangeModel | None = None,
    standing: bool = False,
) -> ScanFeatures:
    """Features drawn from the model itself: motions from the commanded arcs plus
    trivariate t noise with the model's covariance (the matcher's information 1e6 times
    the identity), changed-point counts binomial."""
    g = gaps.size
    v = np.zeros(g) if standing else rng.uniform(0.2, 0.8, g)
    w = np.zeros(g) if standing else rng.uniform(-1.0, 1.0, g)
    mean = command_arc(noise.gain_v * v, noise.gain_w * w, gaps)
    cov = (
        noise.matcher_scale * 1e-6 * np.eye(3)[None]
        + (gaps**2)[:, None, None] * np.diag(noise.b_diag)[None]
        + (gaps**3)[:, None, None] * np.diag(noise.c_diag)[None]
    )
    z = np.einsum("gij,gj->gi", np.linalg.cholesky(cov), rng.standard_normal((g, 3)))
    t = z / np.sqrt(rng.chisquare(noise.nu, g) / noise.nu)[:, None]
    counts = np.zeros((g, 4), dtype=np.int64)
    counts[:, :2] = 350
    if change is not None:
        pi = 1 - (1 - change.false_share) * np.exp(-change.rate_per_s * gaps)
        counts[:, 2] = rng.binomial(350, pi)
    info = np.broadcast_to(1e6 * np.eye(3), (g, 3, 3)).copy()  # a 1 mm / 1 mrad match
    return ScanFeatures(mean + t, info, counts, v, w, np.full(g, standing))


def calibration(
    jitter: float, change: ChangeModel | None = None, noise: MotionNoise = NOISE
) -> ScanChangeCalibration:
    return ScanChangeCalibration(
        geometry=GEOMETRY,
        motion_noise=noise,
        change=change,
        jitter_sd=jitter,
        kappa_window_s=[5.0],
        kappa=[1.0],
        gap_range_s=(0.02, 0.6),
    )


def test_latent_gap_marginal_is_the_integral() -> None:
    # one gap whose likelihood is a Gaussian in Delta: p(data | Delta_bar) must be
    # int N(Delta; 0.1, 0.01^2) LogNormal(Delta; log Delta_bar, s^2) dDelta
    grid = np.geomspace(1e-3, 10.0, 800)
    ll = (-0.5 * ((grid - 0.1) / 0.01) ** 2)[None, :]
    s = 0.25
    post = _latent_gap_posterior(ll, grid, s)
    for dbar in (0.05, 0.1, 0.2):
        i = int(np.argmin(np.abs(post.mean_gap - dbar)))
        db = post.mean_gap[i]

        def integrand(d: float, db: float = db) -> float:
            return float(
                np.exp(-0.5 * ((d - 0.1) / 0.01) ** 2)
                * np.exp(-0.5 * (math.log(d / db) / s) ** 2)
                / (d * s * math.sqrt(2 * math.pi))
            )

        want = quad(integrand, 1e-4, 1.0, points=[0.1], limit=200)[0]
        got = math.exp(float(post.log_evidence[i]))
        assert got == pytest.approx(want, rel=2e-3)
        mean = quad(lambda d: d * integrand(d), 1e-4, 1.0, points=[0.1], limit=200)[0] / want
        assert post.tau_mean[i] == pytest.approx(mean, rel=1e-3)


@pytest.mark.parametrize("jitter", [0.0, 0.25])
def test_intervals_cover_under_the_model_itself(jitter: float) -> None:
    # 200 windows of 59 gaps drawn from the model: the 95 % intervals must cover ~95 %
    # (binomial sd 1.5 %) and the estimate be unbiased (CV ~1 %: mean within ~0.3 %)
    rng = np.random.default_rng(3)
    cal = calibration(max(jitter, 0.05))
    covered, ratios = 0, []
    for _ in range(200):
        gaps = 0.1 * np.exp(jitter * rng.standard_normal(59))
        est = estimate_from_features(synthetic(rng, gaps), cal)
        tau = float(gaps.sum())
        covered += est.interval95[0] <= tau <= est.interval95[1]
        ratios.append(est.map / tau)
        assert est.interval95[0] <= est.map <= est.interval95[1]
    assert 0.91 <= covered / 200 <= 0.985
    assert abs(np.mean(ratios) - 1) < 0.01
    assert 0.002 < np.std(ratios) < 0.05


def test_a_standing_robot_reads_time_off_the_world_change() -> None:
    rng = np.random.default_rng(4)
    change = ChangeModel(rate_per_s=0.3, false_share=0.002)
    cal = calibration(0.05, change)
    ratios, covered = [], 0
    for _ in range(100):
        gaps = np.full(59, 0.1)
        est = estimate_from_features(synthetic(rng, gaps, change=change, standing=True), cal)
        ratios.append(est.map / 5.9)
        covered += est.interval95[0] <= 5.9 <= est.interval95[1]
    assert abs(np.mean(ratios) - 1) < 0.03
    assert covered >= 88
    # without the world-change term a standing robot has nothing but the prior
    flat = estimate_from_features(
        synthetic(rng, np.full(59, 0.1), change=change, standing=True), calibration(0.05)
    )
    assert flat.interval95[1] / flat.interval95[0] > 20 and flat.at_boundary
    assert flat.interval95[0] <= flat.map <= flat.interval95[1]


def test_motion_noise_and_change_rate_are_recovered() -> None:
    rng = np.random.default_rng(5)
    gaps = rng.choice([0.05, 0.1, 0.2, 0.5], 8000)
    fit = _fit_motion_noise(synthetic(rng, gaps), gaps, MotionNoise())
    assert fit.gain_v == pytest.approx(NOISE.gain_v, rel=0.01)
    assert fit.gain_w == pytest.approx(NOISE.gain_w, rel=0.01)
    assert fit.c_diag[2] == pytest.approx(NOISE.c_diag[2], rel=0.2)
    assert 3.5 < fit.nu < 7.5
    change = ChangeModel(rate_per_s=0.4, false_share=0.003)
    f = synthetic(rng, gaps, change=change, standing=True)
    got = _fit_change(f, gaps)
    assert got is not None
    assert got.rate_per_s == pytest.approx(0.4, rel=0.1)
    assert _fit_change(synthetic(rng, gaps, change=change), gaps) is None  # it never stood


def test_gap_likelihood_peaks_at_the_true_gap() -> None:
    rng = np.random.default_rng(6)
    noise = replace(NOISE, nu=50.0)
    f = synthetic(rng, np.full(30, 0.2), noise)
    grid = np.geomspace(0.01, 2.0, 400)
    ll = gap_log_likelihood(f, noise, None, grid).sum(axis=0)
    assert grid[int(np.argmax(ll))] == pytest.approx(0.2, rel=0.03)


@pytest.fixture(scope="module")
def robot_calibration() -> tuple[ScanChangeCalibration, list[tuple[np.ndarray, ...]]]:
    pytest.importorskip("mujoco")
    from chronoception.worlds import RobotWorld, RobotWorldConfig

    world = RobotWorld(RobotWorldConfig(n_beams=120))
    runs = []
    for seed in (11, 12, 13):
        world.reset(seed)
        world.advance(10.0)
        runs.append(world.advance_with_commands(40.0))
    geometry = BeamGeometry.from_angles(world.beam_angles, range_max=world.range_max)
    cal = (
        ScanChangeCalibrator(window_lengths_s=(2.0, 5.0), max_windows=8)
        .fit([(y, t, c) for t, y, c in runs[:2]], geometry)
        .calibration_
    )
    return cal, runs


def test_robot_elapsed_time_from_scans_and_commands(
    robot_calibration: tuple[ScanChangeCalibration, list[tuple[np.ndarray, ...]]],
) -> None:
    from chronoception.perception import nearest_frames

    cal, runs = robot_calibration
    t, y, c = runs[2]  # a run the calibration did not see
    assert cal.change is None  # the wandering robot never stood still
    assert cal.motion_noise.gain_v == pytest.approx(1.0, abs=0.02)
    assert cal.kappa and all(k >= 1.0 for k in cal.kappa)
    ratios, covered = [], 0
    for start in range(0, 600, 100):  # six 5 s windows
        idx = start + nearest_frames(101, 60)
        est = estimate_elapsed_time_from_scans(y[idx], c[idx], cal)
        tau = t[idx[-1]] - t[idx[0]]
        ratios.append(est.map / tau)
        covered += est.interval95[0] <= tau <= est.interval95[1]
        assert est.interval95[0] <= est.map <= est.interval95[1]
    # the moving robot's motion is a far better clock than the world's change (the
    # independent-beam model: CV ~0.4); a few per cent here
    assert abs(np.mean(ratios) - 1) < 0.05 and np.std(ratios) < 0.08
    assert covered >= 5
    back = ScanChangeCalibration.from_json(cal.to_json())
    idx = nearest_frames(101, 60)
    a = estimate_elapsed_time_from_scans(y[idx], c[idx], cal)
    b = estimate_elapsed_time_from_scans(y[idx], c[idx], back)
    assert a.map == b.map and a.interval95 == b.interval95


def test_a_log_of_several_recordings_is_held_out_recording_by_recording(
    robot_calibration: tuple[ScanChangeCalibration, list[tuple[np.ndarray, ...]]],
) -> None:
    """Recordings joined by ``concatenate_recordings`` (with their commands) are the
    calibration's runs: the same model as the runs given one by one, and no window spans
    the break between two (before: two 40 s recordings were cut into four parts by time,
    two of them empty, and the fit failed; five gave windows across a break)."""
    from chronoception.perception import concatenate_recordings
    from chronoception.perception.scan_change import fit_efference_copy

    cal, runs = robot_calibration
    g = cal.geometry
    lidar = (g.angle_min, g.angle_min + g.increment * (g.n_beams - 1), g.range_max)
    y, t, c = concatenate_recordings([(y, t, c) for t, y, c in runs[:2]])
    assert c.shape == (y.shape[0], 2)
    got = fit_efference_copy(y, t, c, lidar, window_lengths_s=(2.0, 5.0), max_windows=8)
    cut = runs[0][0].size
    pieces = [(y[:cut], t[:cut], c[:cut]), (y[cut:], t[cut:], c[cut:])]
    geometry = BeamGeometry(
        lidar[0], (lidar[1] - lidar[0]) / (g.n_beams - 1), g.n_beams, g.range_max
    )
    want = (
        ScanChangeCalibrator(window_lengths_s=(2.0, 5.0), max_windows=8)
        .fit(pieces, geometry)
        .calibration_
    )
    assert got.to_dict() == want.to_dict()
    assert got.gap_range_s[1] < 0.2  # the frames' own gaps: no window across the break


def test_log_runs_are_its_recordings_or_parts_of_one() -> None:
    from chronoception.perception import concatenate_recordings
    from chronoception.perception.scan_change.fitting import _log_runs

    rng = np.random.default_rng(3)
    sizes = [int(v) for v in rng.integers(50, 2000, 6)]
    for k in range(1, 7):
        recs = [(np.zeros((n, 2)), 0.05 * np.arange(n)) for n in sizes[:k]]
        _, t = concatenate_recordings(recs)
        if k > 1:
            assert _log_runs(t) == [0, *np.cumsum(sizes[:k]).tolist()]
    # one unbroken recording: up to four parts of at least 60 s, consecutive
    t = 0.05 * np.arange(4001)  # 200 s: three parts
    edges = _log_runs(t)
    assert edges[0] == 0 and edges[-1] == t.size and len(edges) == 4
    assert np.allclose(np.diff(t[edges[:-1]]), 200.0 / 3, atol=0.05)
    assert _log_runs(0.05 * np.arange(600)) == [0, 600]  # 30 s: one part


def test_concatenate_recordings_keeps_the_commands_in_order() -> None:
    from chronoception.perception import concatenate_recordings

    a = (np.ones((5, 3)), np.arange(5.0), np.full((5, 2), 1.0))
    b = (np.zeros((4, 3)), 10.0 + np.arange(4.0), np.full((4, 2), 2.0))
    y, t, c = concatenate_recordings([a, b])
    assert y.shape == (9, 3) and np.all(np.diff(t) > 0)
    np.testing.assert_array_equal(c[:, 0], [1.0] * 5 + [2.0] * 4)
    with pytest.raises(ValueError, match=r"all be \(frames, timestamps\) pairs or all"):
        concatenate_recordings([a, a[:2]])  # type: ignore[list-item]
    with pytest.raises(ValueError, match=r"recordings\[1\] commands"):
        concatenate_recordings([a, (b[0], b[1], np.zeros((3, 2)))])


def test_frames_of_a_lidar_with_a_shorter_range_are_read_with_its_limit(
    robot_calibration: tuple[ScanChangeCalibration, list[tuple[np.ndarray, ...]]],
) -> None:
    """A 5 m LIDAR reports its misses as 5 m: given that limit, those readings are
    misses (the same estimate as with them missing), and the estimate is as good as the
    calibration's own LIDAR gives; the calibration's own limit changes nothing."""
    from chronoception.perception import (
        Calibration,
        OUKernel,
        estimate_elapsed_time,
        nearest_frames,
    )
    from chronoception.perception.scan_change import frames_geometry

    cal, runs = robot_calibration
    t, y, c = runs[2]
    short = np.minimum(y, 5.0)
    missing = np.where(y >= 5.0, np.nan, y)
    assert np.mean(y >= 5.0) > 0.05  # the 8 x 6 m room has walls beyond 5 m
    ratios = []
    for start in range(0, 600, 100):
        idx = start + nearest_frames(101, 60)
        a = estimate_elapsed_time_from_scans(short[idx], c[idx], cal, range_max=5.0)
        b = estimate_elapsed_time_from_scans(missing[idx], c[idx], cal, range_max=5.0)
        assert a.map == b.map and a.interval95 == b.interval95
        ratios.append(a.map / (t[idx[-1]] - t[idx[0]]))
    assert abs(np.mean(ratios) - 1) < 0.05
    idx = nearest_frames(101, 60)
    own = estimate_elapsed_time_from_scans(y[idx], c[idx], cal)
    same = estimate_elapsed_time_from_scans(y[idx], c[idx], cal, range_max=cal.geometry.range_max)
    assert own.map == same.map and own.interval95 == same.interval95
    assert frames_geometry(cal, None) is cal.geometry
    assert frames_geometry(cal, 5.0).range_max == 5.0
    for bad in (0.0, -1.0, math.nan, True, "5"):
        with pytest.raises(ValueError, match="range_max"):
            estimate_elapsed_time_from_scans(y[idx], c[idx], cal, range_max=bad)  # type: ignore[arg-type]
    gp = Calibration.from_kernel(OUKernel(rate=0.65, noise=0.2), n_sensors=3)
    with pytest.raises(ValueError, match="applies with 'commands' only"):
        estimate_elapsed_time(y[idx][:, :3], gp, range_max=5.0)


def test_calibration_is_the_same_without_its_shortcuts(
    robot_calibration: tuple[ScanChangeCalibration, list[tuple[np.ndarray, ...]]],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The calibration as it was before its shortcuts (every window preparing its own
    scans, the arcs recomputed at every pass, three convolutions of the products): the
    same motion model exactly (the same features), kappa and biases to rounding."""
    from chronoception.perception.scan_change import fitting, likelihood

    cal, runs = robot_calibration
    monkeypatch.setattr(fitting, "PREPARE_ONCE", False)
    monkeypatch.setattr(likelihood, "ARCS_ONCE", False)
    monkeypatch.setattr(likelihood, "ONE_FORWARD_FFT", False)
    before = (
        ScanChangeCalibrator(window_lengths_s=(2.0, 5.0), max_windows=8)
        .fit([(y, t, c) for t, y, c in runs[:2]], cal.geometry)
        .calibration_
    )
    assert before.motion_noise == cal.motion_noise and before.change == cal.change
    np.testing.assert_allclose(before.kappa, cal.kappa, rtol=1e-9)
    np.testing.assert_allclose(before.log_bias, cal.log_bias, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(before.log_bias_se, cal.log_bias_se, rtol=1e-9, atol=1e-15)


def test_bad_input_is_refused(
    robot_calibration: tuple[ScanChangeCalibration, list[tuple[np.ndarray, ...]]],
) -> None:
    cal, runs = robot_calibration
    t, y, c = runs[2]
    with pytest.raises(ValueError, match="120"):
        estimate_elapsed_time_from_scans(y[:10, :50], c[:10], cal)
    with pytest.raises(ValueError, match="one"):
        estimate_elapsed_time_from_scans(y[:10], c[:9], cal)
    with pytest.raises(TypeError, match="ScanChangeCalibration"):
        estimate_elapsed_time_from_scans(y[:10], c[:10], object())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="format"):
        ScanChangeCalibration.from_json('{"format": "other"}')
    with pytest.raises(ValueError, match="timestamps"):
        ScanChangeCalibrator().fit([(y, t[::-1], c)], cal.geometry)
    # no return in any frame (a log of misses): refused, as the kernel model refuses
    # all-missing frames; it was the prior's posterior (MAP 436 s for a 6 s window)
    for blind in (np.full_like(y[:30], np.nan), -y[:30], np.full_like(y[:30], 99.0)):
        with pytest.raises(ValueError, match="no reading of the frames is a return"):
            estimate_elapsed_time_from_scans(blind, c[:30], cal)


def test_too_few_frames_are_refused_in_one_line_that_names_their_count() -> None:
    from chronoception.perception.scan_change.model import prepared_scan_features, scan_features
    from chronoception.perception.scan_matching import prepare_scans

    y, c = np.full((2, GEOMETRY.n_beams), 2.0), np.zeros((2, 2))
    calls = (
        lambda: scan_features(y, c, GEOMETRY),
        lambda: prepared_scan_features(prepare_scans(y, GEOMETRY), np.arange(2), c),
        lambda: estimate_elapsed_time_from_scans(y, c, calibration(0.0)),
    )
    for call in calls:
        with pytest.raises(ValueError) as err:
            call()
        assert str(err.value) == (
            "the scan-change model needs at least 3 frames (2 gaps between scans), got 2; "
            "expected a window of 3 or more frames"
        )


def test_a_robot_that_stood_throughout_knows_nothing_and_says_so() -> None:
    # no world-change term (the calibration never stood) and every gap standing: the
    # frames carry no information; the interval is the whole search range, flagged
    rng = np.random.default_rng(3)
    gaps = np.full(59, 2.0 / 59)
    feats = synthetic(rng, gaps, standing=True)
    cal = ScanChangeCalibration(
        geometry=GEOMETRY,
        motion_noise=NOISE,
        change=None,
        jitter_sd=0.25,
        kappa_window_s=[2.0],
        kappa=[1.0],
        gap_range_s=(0.03, 0.5),
    )
    est = estimate_from_features(feats, cal)
    assert est.at_boundary
    assert est.interval95[0] <= est.map <= est.interval95[1]
    # the search range: mean gaps 0.03 / 30 .. 0.5 * 30 s, less the jitter kernel's edges
    assert est.interval95[0] < 0.5 and est.interval95[1] > 100.0
    assert est.interval95[0] <= 2.0 <= est.interval95[1]
    # the same calibration on a moving robot's window: informative, not flagged
    moving = estimate_from_features(synthetic(rng, gaps), cal)
    assert not moving.at_boundary


def test_kappa_and_bias_are_interpolated_in_log_tau() -> None:
    cal = replace(
        calibration(0.05),
        kappa_window_s=[2.0, 20.0],
        kappa=[4.0, 1.0],
        log_bias=[0.0, -0.01],
        log_bias_se=[0.002, 0.001],
    )
    # halfway in log tau (sqrt(2 * 20)): log kappa and the bias halfway; constant beyond
    mid = math.sqrt(40.0)
    assert cal.kappa_at(mid) == pytest.approx(2.0)
    assert cal.log_bias_at(mid) == pytest.approx(-0.005)
    assert cal.log_bias_se_at(mid) == pytest.approx(0.0015)
    assert cal.kappa_at(0.5) == 4.0 and cal.kappa_at(100.0) == 1.0
    # a file without the new fields (older calibrations) loads and means: no correction
    old = ScanChangeCalibration.from_dict(
        {k: v for k, v in cal.to_dict().items() if k not in ("log_bias_se", "regime_min")}
    )
    assert old.log_bias_se_at(mid) == 0.0 and old.regime_min == []


def test_a_window_that_moves_unlike_the_calibration_is_flagged_and_not_narrowed() -> None:
    from chronoception.perception.scan_change import BETWEEN_WORLD_LOG_BIAS_SD, WINDOW_LENGTHS_S
    from chronoception.perception.scan_change.model import between_world_bias_sd

    rng = np.random.default_rng(8)
    gaps = np.full(59, 0.1)
    # calibrated on a wandering robot (speed 0.2-0.8 m/s, |turn| < 1 rad/s, never
    # standing), whose held-out windows were narrower than the posterior (kappa 0.25)
    cal = replace(
        calibration(0.05),
        kappa=[0.25],
        log_bias=[-0.01],
        log_bias_se=[0.001],
        regime_min=[[0.45, 0.45, 0.0]],
        regime_max=[[0.55, 0.55, 0.0]],
    )
    inside = synthetic(rng, gaps)
    # by default kappa < 1 does not narrow: only the bias's standard error widens it
    est = estimate_from_features(inside, cal)
    assert not est.outside_calibration and est.inflation >= 1.0
    narrowed = estimate_from_features(inside, cal, narrow=True)
    assert narrowed.inflation < 1.0 and narrowed.map == pytest.approx(est.map, rel=1e-12)
    assert narrowed.interval95[1] - narrowed.interval95[0] < est.interval95[1] - est.interval95[0]
    # both intervals from one posterior: each exactly its own call's
    from chronoception.perception.scan_change import estimates_from_features

    for window in (inside, replace(inside, v=np.zeros(59), motion=inside.motion * [0, 0, 1.0])):
        pair = estimates_from_features(window, cal, narrow=(False, True))
        for got, want in zip(
            pair,
            (estimate_from_features(window, cal), estimate_from_features(window, cal, narrow=True)),
            strict=True,
        ):
            assert got.to_dict() == want.to_dict()
            assert np.array_equal(got.posterior, want.posterior)
    assert estimates_from_features(inside, cal, narrow=()) == ()
    with pytest.raises(TypeError, match="'narrow' must be True or False"):
        estimates_from_features(inside, cal, narrow=(False, 1))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="'narrow' must be a sequence"):
        estimates_from_features(inside, cal, narrow=True)  # type: ignore[arg-type]
    # turning in place (no forward speed): outside; kappa >= 1, and the bias, its se and
    # the between-world spread of the bias in the variance, even when narrowing is asked
    turning = replace(inside, v=np.zeros(59), motion=inside.motion * np.array([0, 0, 1.0]))
    flagged = estimate_from_features(turning, cal, narrow=True)
    assert flagged.outside_calibration and flagged.inflation >= 1.0
    assert flagged.interval95[0] <= flagged.map <= flagged.interval95[1]
    width = (est.interval95[1] - est.interval95[0]) / est.map
    assert (flagged.interval95[1] - flagged.interval95[0]) / flagged.map > width
    assert "outside_calibration" in flagged.to_dict(include_posterior=False)
    # the spread at 6 s is interpolated in log tau between the lengths around it
    s_w = between_world_bias_sd(6.0)
    lo, hi = sorted(BETWEEN_WORLD_LOG_BIAS_SD[1:3])
    assert lo <= s_w <= hi
    assert between_world_bias_sd(0.1) == BETWEEN_WORLD_LOG_BIAS_SD[0]
    assert between_world_bias_sd(1e3) == BETWEEN_WORLD_LOG_BIAS_SD[-1]
    assert len(BETWEEN_WORLD_LOG_BIAS_SD) == len(WINDOW_LENGTHS_S)


def test_kappa_narrows_only_from_enough_held_out_windows(
    robot_calibration: tuple[ScanChangeCalibration, list[tuple[np.ndarray, ...]]],
) -> None:
    from chronoception.perception.scan_change import MIN_WINDOWS_TO_NARROW

    cal, _ = robot_calibration
    for length, k in zip(cal.kappa_window_s, cal.kappa, strict=True):
        n = cal.diagnostics[f"{length:g}"]["n_windows"]
        assert k >= 1.0 or n >= MIN_WINDOWS_TO_NARROW
        assert cal.diagnostics[f"{length:g}"]["trimmed_mean_log_error_se"] >= 0.0
    assert len(cal.regime_min) == len(cal.kappa) == len(cal.log_bias_se)
    assert all(
        lo <= hi
        for a, b in zip(cal.regime_min, cal.regime_max, strict=True)
        for lo, hi in zip(a, b, strict=True)
    )


def test_motion_noise_gradient_is_the_derivative_of_its_likelihood() -> None:
    """The analytic gradient of the calibration's motion likelihood against central
    differences, at a point with every parameter away from its default (gains, powers,
    offsets, a standing gap, a singular information matrix)."""
    from chronoception.perception.scan_change.likelihood import (
        _gap_arrays,
        _motion_constant,
        _motion_constant_slope,
        _motion_loglik,
        _motion_loglik_grad,
    )

    rng = np.random.default_rng(11)
    gaps = rng.choice([0.03, 0.1, 0.4], 200)
    f = synthetic(rng, gaps)
    standing = f.standing.copy()
    standing[:10] = True
    info = f.information.copy()
    info[10] = 0.0  # nothing matched: 1e6 identity
    info[11] = rng.normal(size=(3, 3)) @ rng.normal(size=(3, 3)).T * 1e5 + 1e4 * np.eye(3)
    f = replace(f, standing=standing, information=info)
    noise = replace(NOISE, power_v=0.1, power_w=-0.05, offset_m=2e-4, offset_rad=-1e-4)
    x = noise.to_vector()

    def total(p: np.ndarray) -> float:
        n = MotionNoise.from_vector(p)
        out = np.empty((f.n_gaps, 1))
        _motion_loglik(_gap_arrays(f), gaps, n.arrays(), True, 0.0, out)
        return float(out.sum()) + f.n_gaps * _motion_constant(n.nu)

    out = np.empty((f.n_gaps, 1))
    grad = np.empty(14)
    _motion_loglik_grad(_gap_arrays(f), gaps, noise.arrays(), out, grad)
    grad[9] += f.n_gaps * _motion_constant_slope(noise.nu)
    assert float(out.sum()) + f.n_gaps * _motion_constant(noise.nu) == total(x)
    for p in range(14):
        h = 1e-5
        e = np.zeros(14)
        e[p] = h
        numeric = (total(x + e) - total(x - e)) / (2 * h)
        assert grad[p] == pytest.approx(numeric, rel=1e-6, abs=1e-6), p


@pytest.mark.parametrize("arcs_once", [True, False])
def test_gap_likelihood_of_all_candidates_is_each_candidate_alone(
    arcs_once: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """GapLikelihood (the commanded arcs at every candidate computed once, reused at
    every variance gap) against the one-candidate-per-gap path (``own``), column by
    column: the same numbers exactly, with standing gaps, a singular and an indefinite
    information, and the world-change term."""
    from chronoception.perception.scan_change import likelihood
    from chronoception.perception.scan_change.likelihood import (
        GapLikelihood,
        _gap_arrays,
        _motion_constant,
        _motion_loglik,
        change_log_likelihood,
    )

    monkeypatch.setattr(likelihood, "ARCS_ONCE", arcs_once)
    rng = np.random.default_rng(12)
    f = synthetic(rng, rng.choice([0.03, 0.1, 0.4], 40), change=ChangeModel(0.3, 0.01))
    standing = f.standing.copy()
    standing[:6] = True
    info = f.information.copy()
    info[6] = 0.0  # nothing matched
    info[7] = np.diag([1e6, -1e6, 1e6])  # rounding-indefinite: the gap says nothing
    f = replace(f, standing=standing, information=info)
    noise = replace(NOISE, power_v=0.1, power_w=-0.05, offset_m=2e-4, offset_rad=-1e-4)
    change = ChangeModel(0.3, 0.01)
    gaps = np.geomspace(0.005, 2.0, 60)
    cached = GapLikelihood(f, noise, change, gaps)
    for variance_gap in (0.0, 0.08, 0.08, 0.0):  # in any order, the same
        got = cached(variance_gap)
        np.testing.assert_array_equal(got, gap_log_likelihood(f, noise, change, gaps, variance_gap))
        out = np.empty((f.n_gaps, 1))
        for d, g in enumerate(gaps):
            _motion_loglik(
                _gap_arrays(f), np.full(f.n_gaps, g), noise.arrays(), True, variance_gap, out
            )
            want = out[:, 0] + _motion_constant(noise.nu)
            want += change_log_likelihood(f, change, gaps[d : d + 1])[:, 0]
            np.testing.assert_array_equal(got[:, d], want)


@pytest.mark.parametrize("one_forward_fft", [True, False])
def test_latent_gap_moments_are_the_direct_convolutions(
    one_forward_fft: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The latent-gap moments from one forward FFT and three kernels against the three
    convolutions of L, L Delta and L Delta^2 with the jitter kernel summed directly
    (np.convolve: positive terms, accurate to rounding) near the peak of the evidence.
    At the default jitter (0.25) to 1e-10 (the variance, a difference of moments, 1e-9);
    at a narrow one (0.05) fftconvolve of the three products, as before the shortcut,
    is itself 2e-8 off there and its variance 3e-5 (measured): 1e-6 and 1e-3."""
    from chronoception.perception.scan_change import likelihood
    from chronoception.perception.scan_change.likelihood import latent_gap_moments
    from chronoception.perception.scan_change.posterior import _gap_grid

    monkeypatch.setattr(likelihood, "ONE_FORWARD_FFT", one_forward_fft)
    rng = np.random.default_rng(13)
    f = synthetic(rng, rng.uniform(0.05, 0.2, 59), change=ChangeModel(0.3, 0.01))
    f = replace(f, standing=np.arange(59) < 5)
    grid = _gap_grid(0.02 / 30, 0.6 * 30)
    ll = gap_log_likelihood(f, NOISE, ChangeModel(0.3, 0.01), grid)
    for s, rtol, rtol_var in ((0.25, 1e-10, 1e-9), (0.05, 1e-6, 1e-3)):
        mean_gap, log_ev, tau_mean, tau_var = latent_gap_moments(ll, grid, s)
        h = math.log(grid[1] / grid[0])
        half = math.ceil(6.0 * s / h)
        kernel = np.exp(-0.5 * (np.arange(-half, half + 1) * h / s) ** 2)
        kernel /= kernel.sum()
        top = ll.max(axis=1, keepdims=True)
        lik = np.exp(ll - top)
        inner = slice(half, grid.size - half)
        z, m1, m2 = (
            np.stack([np.convolve(row * grid**p, kernel, mode="same") for row in lik])[:, inner]
            for p in range(3)
        )
        np.testing.assert_array_equal(mean_gap, grid[inner])
        with np.errstate(divide="ignore", invalid="ignore"):  # far out z underflows to 0
            want_ev = (np.log(z) + top).sum(axis=0)
            e1, e2 = m1 / z, m2 / z
        near = want_ev > want_ev.max() - 20.0
        assert near.sum() > 20
        np.testing.assert_allclose(log_ev[near], want_ev[near], rtol=rtol)
        np.testing.assert_allclose(tau_mean[near], e1.sum(axis=0)[near], rtol=rtol)
        var = (e2[:, near] - e1[:, near] ** 2).sum(axis=0)
        np.testing.assert_allclose(tau_var[near], var, rtol=rtol_var)


def test_motion_noise_vector_of_a_variance_that_underflowed_is_finite() -> None:
    # a fit can drive a log-variance so low that its exp is 0: the vector (the start of
    # the next fit) must stay finite, without a divide-by-zero warning
    import warnings
    from dataclasses import replace as _replace

    noise = _replace(NOISE, c_diag=(0.0, 1e-3, 0.0), b_diag=(0.0, 1e-4, 1e-3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = noise.to_vector()
    assert np.all(np.isfinite(v))
    back = MotionNoise.from_vector(v)
    assert back.c_diag[1] == pytest.approx(1e-3, rel=1e-12)
    assert back.c_diag[0] < 1e-300 and back.b_diag[0] < 1e-300
    # positive variances go round unchanged
    np.testing.assert_allclose(
        MotionNoise.from_vector(NOISE.to_vector()).arrays(), NOISE.arrays(), rtol=1e-12
    )


def test_a_refit_from_a_variance_that_underflowed_stays_a_fit() -> None:
    # leave-one-run-out refits start from the full fit; where that drove a variance to 0
    # (turn in place: no along-track command error) the refit must still converge
    from dataclasses import replace as _replace

    rng = np.random.default_rng(7)
    gaps = rng.choice([0.05, 0.1, 0.2, 0.5], 4000)
    start = _replace(NOISE, c_diag=(0.0, 0.0, NOISE.c_diag[2]), b_diag=(0.0, 0.0, 1e-4))
    fit = _fit_motion_noise(synthetic(rng, gaps), gaps, start, scales=(1.0,), keep_offsets=True)
    assert np.all(np.isfinite(fit.arrays()))
    assert fit.gain_v == pytest.approx(NOISE.gain_v, rel=0.01)
    assert fit.gain_w == pytest.approx(NOISE.gain_w, rel=0.01)


def test_change_model_and_nu_vectors_stay_finite_at_zero() -> None:
    from dataclasses import replace as _replace

    from chronoception.perception.scan_change import ChangeModel

    assert np.all(np.isfinite(ChangeModel(rate_per_s=0.0, false_share=0.0).to_vector()))
    # nu at exactly 2 (its log(nu - 2) underflowed): a finite vector, not a domain error
    assert np.all(np.isfinite(_replace(NOISE, nu=2.0, matcher_scale=0.0).to_vector()))
