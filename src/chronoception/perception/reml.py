"""Restricted maximum likelihood (REML) of a kernel on standardised frames.

The calibration maximises, over the kernel's log-parameters ``theta`` (the
layout of :attr:`.kernels.StateSpaceKernel.theta`), the restricted
log-likelihood of each sensor with its mean integrated out (Harville 1977;
Patterson & Thompson 1971)

    l_R = -1/2 [ log|K| + y'K^-1 y - (1'K^-1 y)^2 / 1'K^-1 1 + log 1'K^-1 1 + (n - 1) log 2 pi ],

computed in O(N) by the Kalman filter, with its gradient (paper eq. (3), label
eq:Gderivates) by forward sensitivities.  Sums of OU terms take the compiled
fast paths of :mod:`.kalman`; every other kernel the general state-space path
of :mod:`.statespace`, fed with the kernel's matrices at the unique gaps of the
log (regular sampling: a handful).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import scipy
from scipy.optimize import OptimizeResult, minimize

from ..arrays import FloatArray, IntArray
from . import kalman_reml_fast, statespace
from .kernels import StateSpaceKernel

Bounds = list[tuple[float, float]]
#: (h, P_inf, dP_inf, Phi, Q, dPhi, dQ, r, dr): the model arguments of the general REML
ModelArrays = tuple[
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    float,
    FloatArray,
]

#: the REML recursions take the steady-state shortcut of :mod:`.kalman` (frozen gains
#: once the covariance has converged: values within ~1e-13 relative, 2-3x faster on
#: evenly spaced logs); False: the plain recursion, bit-identical to the code before it
STEADY_STATE = True
#: a later optimiser start within this distance (max |d log parameter|) of an optimum
#: already found is abandoned (see :func:`maximise_reml`); 0: off, the default, as
#: 1e-2 saves ~13 % of the evaluations of a robot log's fits but moves a poorly
#: identified parameter's interval by ~4e-5 (the spread between starts)
SAME_OPTIMUM = 0.0
#: the REML fits drive scipy's compiled L-BFGS-B routine directly (:func:`_lbfgsb`: the
#: loop of ``minimize(method="L-BFGS-B")`` without its wrappers, the same iterates bit
#: for bit, 7-13 % less CPU of a robot log's fits); False: through ``minimize``, as
#: before.  The routine is private to scipy: only for the versions whose calling
#: convention this was written and tested against (1.15-1.17), else ``minimize``
DIRECT_LBFGSB = True
#: scipy versions (major, minor) whose private ``_lbfgsb.setulb`` :func:`_lbfgsb` drives
_DIRECT_LBFGSB_SCIPY = ((1, 15), (1, 17))
_SCIPY_VERSION = tuple(int(v) for v in scipy.__version__.split(".")[:2] if v.isdigit())

__all__ = [
    "STEADY_STATE",
    "RemlObjective",
    "gls_mean",
    "lag1_rate",
    "log_parameter_covariance",
    "maximise_reml",
    "maximise_reml_segments",
]


class RemlObjective:
    """REML value and gradient of the rows of ``yT`` [M, N] (gaps ``dts`` [N-1]).

    ``template`` fixes the kernel's terms; only its ``theta`` layout is used.
    Calling it with one ``theta`` [P] evaluates every row under that kernel and
    returns ``(values [M], grads [M, P])``; :attr:`means` then holds the rows'
    GLS means.
    """

    def __init__(self, template: StateSpaceKernel, yT: FloatArray, dts: FloatArray) -> None:
        self.template = template
        self.yT = yT
        self.dts = dts
        m = yT.shape[0]
        self.n_parameters = template.n_parameters
        self.values = np.empty(m)
        self.grads = np.empty((m, self.n_parameters))
        self.means = np.empty(m)
        self.fast = template.is_ou
        if not self.fast:
            gaps, inverse = np.unique(dts, return_inverse=True)
            self._gaps = gaps
            self._gap_idx: IntArray = np.ascontiguousarray(inverse, dtype=np.intp)

    def __call__(self, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        m = self.yT.shape[0]
        if self.fast:
            kalman_reml_fast.reml_batch(
                self.yT,
                self.dts,
                np.broadcast_to(theta, (m, self.n_parameters)).copy(),
                self.values,
                self.grads,
                self.means,
                STEADY_STATE,
            )
        else:
            form = state_space_at(self.template, theta, self._gaps)
            statespace.reml_rows(self.yT, self._gap_idx, *form, self.values, self.grads, self.means)
        return self.values, self.grads


def state_space_at(template: StateSpaceKernel, theta: FloatArray, gaps: FloatArray) -> ModelArrays:
    """The model arguments of :func:`.statespace.reml_value_grad` for one log-parameter
    vector ``theta`` at the unique ``gaps``."""
    kernel = template.with_theta(theta)
    form = kernel.state_space(1, gaps, derivatives=True)
    assert form.dphi is not None and form.dq is not None
    assert form.dp_inf is not None and form.dr is not None
    return (
        form.h,
        form.p_inf[0],
        form.dp_inf[0],
        form.phi[0],
        form.q[0],
        np.ascontiguousarray(form.dphi[0]),
        np.ascontiguousarray(form.dq[0]),
        float(form.r[0]),
        form.dr[0],
    )


def _lbfgsb(
    fun: Callable[[FloatArray], tuple[float, FloatArray]],
    x0: FloatArray,
    bounds: Bounds,
    maxiter: int = 15000,
    ftol: float = 2.2204460492503131e-09,
    gtol: float = 1e-5,
) -> tuple[FloatArray, float]:
    """``minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=bounds, options=...)``'s
    (x, fun) (``maxiter``, ``ftol``, ``gtol`` as its options; the other options its
    defaults), with :data:`DIRECT_LBFGSB` by the loop of scipy's ``_minimize_lbfgsb``
    around the compiled routine: the same calls with the same arguments (the routine
    keeps all its state in the arrays it is given), without the scalar-function
    wrappers and the result's inverse-Hessian operator, each worth more than an
    evaluation of a short log's REML."""
    options = {"maxiter": maxiter, "ftol": ftol, "gtol": gtol}
    tested = _DIRECT_LBFGSB_SCIPY[0] <= _SCIPY_VERSION <= _DIRECT_LBFGSB_SCIPY[1]
    if not (DIRECT_LBFGSB and tested):
        res = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=bounds, options=options)
        return np.asarray(res.x, dtype=np.float64), float(res.fun)
    from scipy.optimize import _lbfgsb as routine

    m, maxls, maxfun = 10, 20, 15000  # minimize's maxcor, maxls, maxfun
    n = len(bounds)
    lower = np.array([float(lo) for lo, _ in bounds])
    upper = np.array([float(hi) for _, hi in bounds])
    x = np.array(np.clip(np.asarray(x0, dtype=np.float64).ravel(), lower, upper))
    # scipy's bound codes: 0 none, 1 lower only, 2 both, 3 upper only
    no_lo, no_hi = np.isinf(lower), np.isinf(upper)
    nbd = np.where(no_lo, np.where(no_hi, 0, 3), np.where(no_hi, 1, 2)).astype(np.int32)
    low_bnd = np.where(no_lo, 0.0, lower)
    upper_bnd = np.where(no_hi, 0.0, upper)
    f: float | FloatArray = np.array(0.0, dtype=np.float64)
    g = np.zeros(n, dtype=np.float64)
    wa = np.zeros(2 * m * n + 5 * n + 11 * m * m + 8 * m, np.float64)
    iwa = np.zeros(3 * n, dtype=np.int32)
    task = np.zeros(2, dtype=np.int32)
    ln_task = np.zeros(2, dtype=np.int32)
    lsave = np.zeros(4, dtype=np.int32)
    isave = np.zeros(44, dtype=np.int32)
    dsave = np.zeros(29, dtype=np.float64)
    factr = ftol / np.finfo(float).eps
    n_iterations = n_evaluations = 0
    while True:
        g = g.astype(np.float64)
        routine.setulb(
            m, x, low_bnd, upper_bnd, nbd, f, g, factr, gtol, wa, iwa, task, lsave, isave,
            dsave, maxls, ln_task,
        )  # fmt: skip
        if task[0] == 3:  # f and g wanted at x
            f, g = fun(np.copy(x))
            f = float(f)
            g = np.atleast_1d(g)
            n_evaluations += 1
        elif task[0] == 1:  # a new iterate
            n_iterations += 1
            if n_iterations >= maxiter:
                task[0], task[1] = 5, 504
            elif n_evaluations > maxfun:
                task[0], task[1] = 5, 502
        else:
            break
    return x, float(f)


def maximise_reml(
    objective: RemlObjective, starts: list[FloatArray], bounds: Bounds
) -> tuple[FloatArray, float]:
    """Maximise the summed REML of the objective's rows over one shared ``theta``.

    L-BFGS-B from each start (clipped into ``bounds``); returns the best
    ``(theta, summed REML)``.  A later start is abandoned once an iterate comes
    within ``SAME_OPTIMUM`` (log scale) of an optimum already found without a
    higher REML there: it is heading for that optimum (most starts of a one-term
    fit end in the same one), and would end in a tie at the optimiser's resolution.
    """
    npar = len(bounds)

    def negative(theta: FloatArray) -> tuple[float, FloatArray]:
        values, grads = objective(theta)
        val = -float(values.sum())
        if not math.isfinite(val):
            return 1e300, np.zeros(npar)
        return val, -grads.sum(axis=0)

    found: list[tuple[FloatArray, float]] = []

    def known_optimum(intermediate_result: OptimizeResult) -> None:
        x, fun = intermediate_result.x, float(intermediate_result.fun)
        for theta, val in found:
            if fun >= val and float(np.max(np.abs(x - theta))) <= SAME_OPTIMUM:
                raise StopIteration

    best_theta = starts[0]
    best_val = math.inf
    for x0 in starts:
        x0 = np.clip(x0, [lo for lo, _ in bounds], [hi for _, hi in bounds])
        if found and SAME_OPTIMUM > 0.0:
            res = minimize(
                negative,
                x0,
                jac=True,
                method="L-BFGS-B",
                bounds=bounds,
                options={"maxiter": 500, "ftol": 1e-13, "gtol": 1e-7},
                callback=known_optimum,
            )
            x, fun = np.asarray(res.x, dtype=np.float64), float(res.fun)
        else:
            x, fun = _lbfgsb(negative, x0, bounds, maxiter=500, ftol=1e-13, gtol=1e-7)
        if fun < best_val:
            best_val = fun
            best_theta = x
        found.append((x, fun))
    return best_theta, -best_val


def maximise_reml_segments(
    template: StateSpaceKernel,
    segments: list[tuple[FloatArray, FloatArray]],
    start: FloatArray,
    bounds: Bounds,
) -> FloatArray:
    """One kernel for several independent segments ``(z [n], dts [n-1])``, each with its own mean."""
    npar = start.shape[0]
    objectives = [RemlObjective(template, z[None, :], d) for z, d in segments]

    def negative(theta: FloatArray) -> tuple[float, FloatArray]:
        total, grad = 0.0, np.zeros(npar)
        for objective in objectives:
            values, grads = objective(theta)
            total += float(values[0])
            grad += grads[0]
        if not math.isfinite(total):
            return 1e300, np.zeros(npar)
        return -total, -grad

    return _lbfgsb(negative, start, bounds)[0]


def log_parameter_covariance(
    objective: RemlObjective, theta: FloatArray, bounds: Bounds
) -> FloatArray:
    """Covariance of the log-parameters: inverse observed information (free parameters only).

    The Hessian is the central difference (h = 1e-4) of the analytic gradient;
    parameters within 1e-3 of a bound, or an information matrix that is not
    positive definite, give NaN.
    """
    npar = theta.shape[0]

    def grad(th: FloatArray) -> FloatArray:
        total: FloatArray = objective(th)[1].sum(axis=0)
        return total

    free = np.array(
        [lo + 1e-3 < theta[p] < hi - 1e-3 for p, (lo, hi) in enumerate(bounds)], dtype=bool
    )
    cov = np.full((npar, npar), np.nan)
    idx = np.flatnonzero(free)
    if idx.size == 0:
        return cov
    h = 1e-4
    hess = np.empty((idx.size, idx.size))
    for c, p in enumerate(idx):
        e = np.zeros(npar)
        e[p] = h
        hess[:, c] = (grad(theta + e)[idx] - grad(theta - e)[idx]) / (2 * h)
    hess = 0.5 * (hess + hess.T)
    try:
        sub = np.linalg.inv(-hess)
    except np.linalg.LinAlgError:
        return cov
    if np.any(np.diag(sub) <= 0):
        return cov
    cov[np.ix_(idx, idx)] = sub
    return cov


def gls_mean(
    template: StateSpaceKernel, y: FloatArray, dts: FloatArray, theta: FloatArray
) -> tuple[float, float]:
    """GLS estimate of a constant mean of ``y`` and its variance 1 / (1' K^-1 1) under ``theta``."""
    if template.is_ou:
        rates = np.exp(theta[list(template.rate_indices)])
        scales = np.exp(theta[[p + 1 for p in template.rate_indices]])
        return kalman_reml_fast.gls_mean(y, dts, rates, scales, math.exp(theta[-1]), STEADY_STATE)
    gaps, inverse = np.unique(dts, return_inverse=True)
    g = np.empty(theta.shape[0])
    _, mu, cc, _ = statespace.reml_value_grad(
        y, np.ascontiguousarray(inverse, dtype=np.intp), *state_space_at(template, theta, gaps), g
    )
    return mu, 1.0 / cc


def lag1_rate(z: FloatArray, dt: float) -> float:
    """Rough lambda from the lag-1 autocorrelation (a starting point for the optimiser)."""
    a, b = z[:-1], z[1:]
    ok = ~(np.isnan(a) | np.isnan(b))
    if ok.sum() < 3:
        return 1.0 / dt
    rho = float(np.corrcoef(a[ok], b[ok])[0, 1]) if np.std(a[ok]) > 0 and np.std(b[ok]) > 0 else 0.5
    rho = min(max(rho, 0.05), 0.995)
    return -math.log(rho) / dt
