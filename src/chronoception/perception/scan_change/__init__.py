"""Elapsed time from how scans change, with the robot's own movement as a known input.

The independent-beam OU model (:mod:`.estimation`) reads time off how much each beam's
range changes.  On a moving robot most of that change is the robot's own motion: the
whole scan turns and shifts with it, and beams see the same objects.  This model
separates the two, scan pair by scan pair (a first-order Markov model over scans):

1. **Self-motion.** Scan matching (:mod:`.scan_matching`) measures the rigid motion
   m_k = (t_x, t_y, dtheta) between frames k and k+1.  The robot's velocity commands
   (its efference copy, :mod:`.motion`) say what motion a gap of Delta seconds makes:
   the arc f(g_v v_k, g_w omega_k, Delta).  So

       m_k | Delta_k ~ t_nu( f(g_v v_k, g_w omega_k, Delta_k),  c_H H_k^-1 + Delta_k^2 B + Delta_k^3 C ),

   a trivariate Student t: c_H H_k^-1 is the scan matcher's uncertainty (H_k its
   Gauss-Newton information), Delta^2 B a velocity-level mismatch between command and
   motion, Delta^3 C the command's wander within the gap (for a velocity that moves as a
   random walk between set-points, the integrated error grows as Delta^3; both are
   zero in a gap where the robot stood still, which its motion then says nothing
   about), heavy tails for failed matches.  Gains g (executed / commanded) and B, C (diagonal), c_H, nu are
   fitted by maximum likelihood on the calibration log, whose gaps are known.
2. **World change.**  While the robot stands still (its commands zero at both ends of
   a gap) the scan changes only where the world moves.  Of the points of scan k+1
   that scan k explains (associated), n_k have a residual beyond ``change_threshold_m``:

       n_k ~ Binomial(a_k, pi_k),  pi_k = 1 - (1 - eps) exp(-rho Delta_k),

   rho the rate at which the world changes a beam, eps the share that noise and the
   scan matcher change.  Fitted by maximum likelihood on the standing gaps of the
   calibration log (none: the term is off, and a robot that stands still the whole
   interval has only the prior).  rho is what a busier world has more of: a robot
   that stands in a busier world than its calibration's judges the time longer, and
   nothing tells it otherwise.  While the robot moves its own motion says far more,
   and how much it uncovers is not modelled: the term is used for standing gaps only.
3. **Gaps.**  The N frames of an estimate are nearly, not exactly, evenly spaced (the
   real frames nearest an even grid).  Each gap has its own Delta_k, with
   log Delta_k ~ N(log Delta_bar, s_j^2) given the mean gap Delta_bar, and the elapsed
   time is tau = sum_k Delta_k.  Given Delta_bar the gaps are independent, so
   p(data | Delta_bar) = prod_k int p(m_k, n_k | Delta) p(Delta | Delta_bar) dDelta is
   exact on a grid of Delta (O(N) per candidate), and given Delta_bar each gap's
   posterior mean and variance add up to those of tau.  A gap whose motion is measured
   counts with its own length; a gap where the robot stood still falls back on the
   world's change and on Delta_bar.
4. **Honest spread.**  Gaps of one window are not independent (commands err alike for
   a while; how busy the world is varies slowly), so the posterior can be too narrow;
   where the latent gaps' jitter is wider than the frames' real spacing it is too wide.
   At calibration, windows of known length (2-30 s, overlapping by half) of the
   calibration runs are estimated with models fitted *without* their run (leave one
   run out: the run-to-run variation of the world enters).  At each window length, the
   trimmed mean b of their errors log(tau_hat / tau) is the model's bias there (about
   -1 % at 30 s: over half a second a robot's speed dips between the commands it was
   sampled at, and never rises above them), se(b) its standard error from the runs'
   own means (the run is what varies), z = (log tau_hat - log tau - b) / sd(log tau |
   data), and kappa = (q_95(|z|) / 1.96)^2 the factor by which the posterior variance
   of log tau is off (the sandwich idea of :mod:`.dependence`, measured on held-out
   runs; a quantile rather than mean z^2, which a few failed scan matches would
   dominate).  Estimation interpolates b, se(b) and log kappa in log tau between the
   window lengths, takes b out of log tau and stretches the posterior about its mode
   to the variance max(kappa, 1) sd^2 + se(b)^2.  The run-to-run part of the bias is
   inside kappa (each run's errors come from models that did not see it).  A kappa
   below 1 (recorded from ``MIN_WINDOWS_TO_NARROW`` windows or more) would narrow the
   posterior; that is right in the calibration's own world and too narrow where the
   world differs (measured on the perception benchmark: held-out coverage 0.68-0.83
   at 20-30 s in five worlds), so it is used only when asked (``narrow=True``).  What
   a world unlike the calibration's adds is not known: a window whose own movement
   (mean commanded speed and turn rate, share of the time standing) lies outside the
   range the calibration windows of its length covered is flagged
   ``outside_calibration``, and the bias counts as unknown in its variance:
   b^2 + se(b)^2 + s_w^2, the correction the model needed at home and
   ``BETWEEN_WORLD_LOG_BIAS_SD`` (s_w, how much that correction varied across the
   benchmark's development worlds).  How well that covers is measured on held-out
   worlds (``perception-benchmark``).

5. **Only the arc carries time.**  The covariance of a gap's motion grows with Delta,
   so a likelihood that lets it vary with the candidate Delta also reads time off how
   *scattered* the motions are - a statement about the robot's command noise that holds
   only where the calibration measured it (a robot that turns in place scatters
   differently from one that wanders: measured, -12 % at 30 s held out).  Estimation
   therefore evaluates a pilot with the full model, then holds the command terms at
   the pilot's mean gap and lets only the commanded arc depend on Delta (twice): a
   weighted least-squares fit of the arcs, which does not need the variance function
   to be right (quasi-likelihood; Wedderburn 1974; McCullagh & Nelder 1989, ch. 9).

Calibrate with :class:`ScanChangeCalibrator` (or :func:`calibrate_scan_change`) on
recordings with timestamps and commands; estimate with
:func:`estimate_elapsed_time_from_scans` on frames and commands alone.
"""

from __future__ import annotations

from .fitting import (
    ScanChangeCalibrator,
    calibrate_scan_change,
    fit_efference_copy,
)
from .likelihood import gap_log_likelihood
from .model import (
    BETWEEN_WORLD_LOG_BIAS_SD,
    MIN_WINDOWS_TO_NARROW,
    SCAN_CHANGE_FORMAT,
    WINDOW_LENGTHS_S,
    ChangeModel,
    MotionNoise,
    ScanChangeCalibration,
    ScanFeatures,
    movement_regime,
    scan_features,
)
from .posterior import (
    estimate_elapsed_time_from_scans,
    estimate_from_features,
    estimates_from_features,
    frames_geometry,
    window_features,
)

__all__ = [
    "BETWEEN_WORLD_LOG_BIAS_SD",
    "MIN_WINDOWS_TO_NARROW",
    "SCAN_CHANGE_FORMAT",
    "WINDOW_LENGTHS_S",
    "ChangeModel",
    "MotionNoise",
    "ScanChangeCalibration",
    "ScanChangeCalibrator",
    "ScanFeatures",
    "calibrate_scan_change",
    "estimate_elapsed_time_from_scans",
    "estimate_from_features",
    "estimates_from_features",
    "fit_efference_copy",
    "frames_geometry",
    "gap_log_likelihood",
    "movement_regime",
    "scan_features",
    "window_features",
]
