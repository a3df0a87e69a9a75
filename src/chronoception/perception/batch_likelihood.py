"""The likelihood core of :mod:`.batch`: the log-likelihoods of many agents' frames at
their candidate durations in one compiled pass (the Kalman recursion of
:func:`.kalman._ou_loglik_shared`, its variance half for all candidates side by side and
cached per (kernel, frames, candidates), its mean half vectorised with the reference's
roundings, and numpy's pairwise sum over sensors reproduced bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numpy.typing import NDArray

from ..arrays import FloatArray, IntArray
from . import kalman

__all__: list[str] = []


@numba.njit(cache=True, nogil=True)
def _block_sum(a: FloatArray, lo: int, n: int) -> float:
    """numpy's pairwise summation of a[lo:lo + n] for n <= 128: a plain sum below 8
    terms, else eight accumulators and the tail."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return float(res)


#: numpy's pairwise summation adds ranges of at most this many terms directly
_PAIRWISE_BLOCK = 128


@numba.njit(cache=True, nogil=True)
def _pairwise_sum(a: FloatArray, lo: int, n: int) -> float:
    """numpy's pairwise summation of a[lo:lo + n] (what ``np.add.reduce`` does for
    float64): the reference sums over sensors with ``.sum(axis=1)``, and this gives the
    same bits (tested). A range of more than 128 terms is split where numpy splits it
    (half of it, less its remainder by 8), each part summed alike and the two added,
    down to blocks of at most 128 (:func:`_block_sum`). The splits run on explicit
    stacks, not as recursive calls: numba's on-disk cache of a recursive function
    crashed when loaded."""
    if n <= _PAIRWISE_BLOCK:
        return _block_sum(a, lo, n)
    # depth-first over the split tree, left part first: each right part waits in `todo`,
    # each finished part in `done` (with its depth) until the part beside it is finished
    # too, and then the two are added
    todo = np.empty((64, 3), dtype=np.intp)  # (lo, n, depth)
    done = np.empty(64)
    done_depth = np.empty(64, dtype=np.intp)
    todo[0, 0], todo[0, 1], todo[0, 2] = lo, n, 0
    n_todo = 1
    n_done = 0
    while n_todo > 0:
        n_todo -= 1
        part_lo, part_n, depth = todo[n_todo, 0], todo[n_todo, 1], todo[n_todo, 2]
        while part_n > _PAIRWISE_BLOCK:
            half = part_n // 2
            half -= half % 8
            depth += 1
            todo[n_todo, 0], todo[n_todo, 1], todo[n_todo, 2] = part_lo + half, part_n - half, depth
            n_todo += 1
            part_n = half
        res = _block_sum(a, part_lo, part_n)
        while n_done > 0 and done_depth[n_done - 1] == depth:
            n_done -= 1
            res = done[n_done] + res
            depth -= 1
        done[n_done] = res
        done_depth[n_done] = depth
        n_done += 1
    return float(done[0])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _variance_recursions(
    rate: float,
    scale2: float,
    noise2: float,
    spacings: FloatArray,
    n: int,
    inv_s: FloatArray,
    gain: FloatArray,
    phi: FloatArray,
    const: FloatArray,
) -> None:
    """The data-free half of :func:`.kalman._ou_loglik_shared` for every candidate
    spacing at once: inv_s, gain [n, T] (frame-major), phi and the constant
    ``logdet + n log(2 pi)`` [T].

    The same IEEE operations per candidate, in the same order, as the reference's
    one-candidate-at-a-time loop (no fast-math, so no contraction): the candidates'
    recursions are independent, and running them side by side lets the divisions of
    many candidates overlap instead of waiting on one candidate's chain.
    """
    n_t = spacings.shape[0]
    phi2 = np.empty(n_t)
    q = np.empty(n_t)
    p = np.empty(n_t)
    prod = np.empty(n_t)
    logdet = np.zeros(n_t)
    for t in range(n_t):
        phi[t], q[t] = kalman._ou_step(rate, scale2, spacings[t])
        phi2[t] = phi[t] * phi[t]
        p[t] = scale2
        prod[t] = 1.0
    for k in range(n):
        for t in range(n_t):
            s = p[t] + noise2
            inv_s[k, t] = 1.0 / s
            gain[k, t] = phi[t] * p[t] / s
            prod[t] *= s
            p[t] = phi2[t] * (p[t] * noise2 / s) + q[t]
        for t in range(n_t):  # the reference's flush, after prod *= s of frame k
            if prod[t] > kalman._PROD_HI or prod[t] < kalman._PROD_LO:
                logdet[t] += math.log(prod[t])
                prod[t] = 1.0
    for t in range(n_t):
        logdet[t] += math.log(prod[t])
        const[t] = logdet[t] + n * kalman.LOG_2PI


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _mean_recursions(
    y: FloatArray,
    n: int,
    inv_s: FloatArray,
    gain: FloatArray,
    phi: FloatArray,
    mean: FloatArray,
    quad: FloatArray,
) -> None:
    """The data half of :func:`.kalman._ou_loglik_shared` for every candidate at once:
    y [N, M], inv_s / gain [N, T], phi [T] -> quad [M, T] (mean [M, T] is work space;
    both start at 0).

    Per frame, sensor and candidate: v = y - m; quad += (v v) / S; m <- phi m + (phi K) v,
    the expressions of :func:`.kalman._mean_recursion_row` in its order. Neither is
    compiled with fast-math, so every operation is rounded on its own (no fused
    multiply-add, no reordering) and the two give the same bits whichever loop a
    machine's compiler vectorises and how wide: here the candidates are the
    vectorised dimension, there the sensors.

    Frames are taken four at a time (then one by one for the rest): each (sensor,
    candidate)'s m and quad are loaded once, stepped through the four frames in order
    and stored once, the same operations on each in the same order as frame by frame
    (only fewer loads and stores).
    """
    n_t = phi.shape[0]
    n_sensors = y.shape[1]
    k = 0
    while k + 4 <= n:
        inv0, inv1, inv2, inv3 = inv_s[k], inv_s[k + 1], inv_s[k + 2], inv_s[k + 3]
        gain0, gain1, gain2, gain3 = gain[k], gain[k + 1], gain[k + 2], gain[k + 3]
        for i in range(n_sensors):
            y0, y1, y2, y3 = y[k, i], y[k + 1, i], y[k + 2, i], y[k + 3, i]
            m_i = mean[i]
            q_i = quad[i]
            for t in range(n_t):
                m_t = m_i[t]
                q_t = q_i[t]
                phi_t = phi[t]
                v = y0 - m_t
                q_t += v * v * inv0[t]
                m_t = phi_t * m_t + gain0[t] * v
                v = y1 - m_t
                q_t += v * v * inv1[t]
                m_t = phi_t * m_t + gain1[t] * v
                v = y2 - m_t
                q_t += v * v * inv2[t]
                m_t = phi_t * m_t + gain2[t] * v
                v = y3 - m_t
                q_t += v * v * inv3[t]
                m_i[t] = phi_t * m_t + gain3[t] * v
                q_i[t] = q_t
        k += 4
    while k < n:
        inv_k = inv_s[k]
        gain_k = gain[k]
        for i in range(n_sensors):
            y_ki = y[k, i]
            m_i = mean[i]
            q_i = quad[i]
            for t in range(n_t):
                v = y_ki - m_i[t]
                q_i[t] += v * v * inv_k[t]
                m_i[t] = phi[t] * m_i[t] + gain_k[t] * v
        k += 1


@numba.njit(cache=True, nogil=True)
def _summed_logliks(
    y: FloatArray,
    lengths: IntArray,
    rate: FloatArray,
    scale2: FloatArray,
    noise2: FloatArray,
    taus: FloatArray,
    out: FloatArray,
) -> None:
    """Log-likelihoods of B recordings at candidate durations, each under its own shared
    OU kernel: y [B, N_max, M] (row b's first ``lengths[b]`` frames, centred), taus
    [B, T] -> out [B, T], the sum over sensors.

    The reference's arithmetic: the recursion :func:`.likelihood.loglik_matrix` runs for
    a shared OU kernel (:func:`.kalman._ou_loglik_shared`) at spacings tau / (N - 1),
    summed over sensors as numpy sums, every candidate's value the reference's bit for
    bit (tested): the variance and mean recursions run for all candidates side by side
    (:func:`_variance_recursions`, :func:`_mean_recursions`).
    """
    n_b, n_max, m = y.shape
    n_t = taus.shape[1]
    per_sensor = np.empty(m)
    spacings = np.empty(n_t)
    inv_s = np.empty((n_max, n_t))
    gain = np.empty((n_max, n_t))
    phi = np.empty(n_t)
    const = np.empty(n_t)
    mean = np.empty((m, n_t))
    quad = np.empty((m, n_t))
    for b in range(n_b):
        n = lengths[b]
        for t in range(n_t):
            spacings[t] = taus[b, t] / (n - 1)
        _variance_recursions(rate[b], scale2[b], noise2[b], spacings, n, inv_s, gain, phi, const)
        mean[:] = 0.0
        quad[:] = 0.0
        _mean_recursions(y[b], n, inv_s, gain, phi, mean, quad)
        for t in range(n_t):
            for i in range(m):
                per_sensor[i] = -0.5 * (quad[i, t] + const[t])
            out[b, t] = 0.0 + _pairwise_sum(per_sensor, 0, m)


@numba.njit(cache=True, nogil=True)
def _fill_variances(
    slots: IntArray,
    rate: FloatArray,
    scale2: FloatArray,
    noise2: FloatArray,
    lengths: IntArray,
    grids: FloatArray,
    offsets: IntArray,
    inv_s: FloatArray,
    gain: FloatArray,
    phi: FloatArray,
    const: FloatArray,
) -> None:
    """The variance recursions of new cache slots (see :class:`_VarianceCache`): slot
    ``slots[j]`` of kernel (rate, scale2, noise2)[j], ``lengths[j]`` frames and candidate
    durations ``grids[j]`` [T], at ``offsets[slot]`` of the flat stores."""
    n_t = grids.shape[1]
    spacings = np.empty(n_t)
    for j in range(slots.shape[0]):
        n = lengths[j]
        for t in range(n_t):
            spacings[t] = grids[j, t] / (n - 1)  # what _summed_logliks divides
        at = offsets[slots[j]]
        _variance_recursions(
            rate[j],
            scale2[j],
            noise2[j],
            spacings,
            n,
            inv_s[at : at + n * n_t].reshape((n, n_t)),
            gain[at : at + n * n_t].reshape((n, n_t)),
            phi[slots[j] * n_t : (slots[j] + 1) * n_t],
            const[slots[j] * n_t : (slots[j] + 1) * n_t],
        )


@numba.njit(cache=True, nogil=True)
def _cached_logliks(
    y: FloatArray,
    lengths: IntArray,
    slot: IntArray,
    offsets: IntArray,
    inv_s: FloatArray,
    gain: FloatArray,
    phi: FloatArray,
    const: FloatArray,
    out: FloatArray,
) -> None:
    """:func:`_summed_logliks` with the variance recursions read from cache slots: row b
    uses slot ``slot[b]`` (its kernel, length and candidates) -> out [B, T]."""
    n_b, _, m = y.shape
    n_t = out.shape[1]
    per_sensor = np.empty(m)
    mean = np.empty((m, n_t))
    quad = np.empty((m, n_t))
    for b in range(n_b):
        n = lengths[b]
        at = offsets[slot[b]]
        s = slot[b]
        phi_b = phi[s * n_t : (s + 1) * n_t]
        mean[:] = 0.0
        quad[:] = 0.0
        _mean_recursions(
            y[b],
            n,
            inv_s[at : at + n * n_t].reshape((n, n_t)),
            gain[at : at + n * n_t].reshape((n, n_t)),
            phi_b,
            mean,
            quad,
        )
        for t in range(n_t):
            c = const[s * n_t + t]
            for i in range(m):
                per_sensor[i] = -0.5 * (quad[i, t] + c)
            out[b, t] = 0.0 + _pairwise_sum(per_sensor, 0, m)


#: floats the variance cache of one estimator may hold in its two largest stores (about
#: 2 x 64 MB); when full it starts again empty
_CACHE_FLOATS = 8_000_000


_Array = TypeVar("_Array", bound=NDArray[Any])


def _grown(a: _Array, rows: int) -> _Array:
    """``a`` with room for ``rows`` rows (the new ones uninitialised)."""
    out = np.empty((rows, *a.shape[1:]), dtype=a.dtype)
    out[: a.shape[0]] = a
    return cast(_Array, out)


class _VarianceCache:
    """The data-free half of the likelihood, kept per (kernel, frames, candidates).

    The innovation variances and gains of the Kalman recursion depend on the kernel,
    the number of frames and the candidate durations only, and the candidates of a pass
    are fixed by the kernel and the frames (coarse pass) and by the coarse span the
    data chose (fine pass: a few dozen spans in practice), so a trainer's recordings
    share a few hundred such recursions per calibration. Each is computed once (the
    same operations as :func:`_summed_logliks`) and every recording then runs only the
    data half.
    """

    def __init__(self, n_t: int) -> None:
        self.n_t = n_t
        self.slots: dict[tuple[int, int, int, int], int] = {}
        self.offsets = np.zeros(256, dtype=np.intp)
        self.grids = np.zeros((256, n_t))
        self.phi = np.zeros(256 * n_t)
        self.const = np.zeros(256 * n_t)
        self.inv_s = np.zeros(1 << 18)
        self.gain = np.zeros(1 << 18)
        self.used = 0

    def _reserve(self, n_new: int, floats: int) -> None:
        """Room for ``n_new`` more slots and ``floats`` more floats per large store."""
        if self.slots and self.used + floats > _CACHE_FLOATS:
            # full: start again empty (keeping the memory)
            self.slots = {}
            self.used = 0
        slots = len(self.slots) + n_new
        if slots > self.offsets.size:
            size = max(4 * self.offsets.size, slots)
            self.offsets = _grown(self.offsets, size)
            self.grids = _grown(self.grids, size)
            self.phi = _grown(self.phi, size * self.n_t)
            self.const = _grown(self.const, size * self.n_t)
        if self.used + floats > self.inv_s.size:
            size = max(4 * self.inv_s.size, self.used + floats)
            self.inv_s = _grown(self.inv_s[: self.used], size)
            self.gain = _grown(self.gain[: self.used], size)

    def slots_of(
        self,
        keys: list[tuple[int, int, int, int]],
        kernels: FloatArray,
        lengths: IntArray,
        grids: Callable[[IntArray], FloatArray],
    ) -> IntArray:
        """The slot of each row's key (kernel id, frames, i0, i1), filled where new:
        ``kernels`` [B, 3] (rate, scale2, noise2), ``grids(rows)`` the candidates of
        those rows [R, T]."""
        out = np.empty(len(keys), dtype=np.intp)
        new: dict[tuple[int, int, int, int], list[int]] = {}
        for b, key in enumerate(keys):
            known = self.slots.get(key)
            if known is None:
                new.setdefault(key, []).append(b)
            else:
                out[b] = known
        if new:
            firsts = np.array([rows[0] for rows in new.values()], dtype=np.intp)
            floats = int(lengths[firsts].sum()) * self.n_t
            before = len(self.slots)
            self._reserve(len(new), floats)
            if len(self.slots) < before:  # the cache was emptied: every row is new
                return self.slots_of(keys, kernels, lengths, grids)
            fresh = np.arange(len(self.slots), len(self.slots) + len(new), dtype=np.intp)
            at = self.used + np.concatenate([[0], np.cumsum(lengths[firsts])[:-1]]) * self.n_t
            self.offsets[fresh] = at
            candidates = grids(firsts)
            self.grids[fresh] = candidates
            _fill_variances(
                fresh,
                np.ascontiguousarray(kernels[firsts, 0]),
                np.ascontiguousarray(kernels[firsts, 1]),
                np.ascontiguousarray(kernels[firsts, 2]),
                np.ascontiguousarray(lengths[firsts]),
                np.ascontiguousarray(candidates),
                self.offsets,
                self.inv_s,
                self.gain,
                self.phi,
                self.const,
            )
            self.used += floats
            for slot, (key, rows) in zip(fresh, new.items(), strict=True):
                self.slots[key] = int(slot)
                out[rows] = slot
        return out

    def logliks(self, yc: FloatArray, lengths: IntArray, slot: IntArray) -> FloatArray:
        """Summed log-likelihoods [B, T] of every row at its slot's candidates."""
        out = np.empty((yc.shape[0], self.n_t))
        _cached_logliks(
            yc, lengths, slot, self.offsets, self.inv_s, self.gain, self.phi, self.const, out
        )
        return out


@numba.njit(cache=True, nogil=True)
def _per_sensor_logliks(
    y: FloatArray,
    lengths: IntArray,
    src: IntArray,
    n_terms: IntArray,
    rates: FloatArray,
    scale2: FloatArray,
    noise2: FloatArray,
    taus: FloatArray,
    out: FloatArray,
) -> None:
    """Log-likelihoods [B, T] of B recordings y [B, N_max, m] (row b's first
    ``lengths[b]`` frames, centred, complete) at candidate durations ``taus`` [B, T],
    each under its source's kernel of per-sensor OU terms: source s = ``src[b]`` has
    ``n_terms[s]`` terms, ``rates``/``scale2`` [S, J_max, m_max] and ``noise2`` [S, m_max]
    (its first m sensors used).

    The reference's own filters on the reference's arguments (what
    :func:`.likelihood.loglik_matrix` calls for such a kernel: one term,
    :func:`.kalman._ou_loglik_per_sensor_complete`; more, :func:`.kalman._sum_ou_loglik`
    with unit steps), summed over sensors as numpy sums: every value is the reference's
    bit for bit (tested), without its per-recording Python work.
    """
    n_b, n_max, m = y.shape
    n_t = taus.shape[1]
    per_sensor = np.empty((n_t, m))
    spacings = np.empty(n_t)
    steps = np.ones(max(n_max - 1, 0))
    for b in range(n_b):
        n = lengths[b]
        s = src[b]
        nj = n_terms[s]
        for t in range(n_t):
            spacings[t] = taus[b, t] / (n - 1)
        if nj == 1:
            kalman._ou_loglik_per_sensor_complete(
                np.ascontiguousarray(y[b, :n]),
                np.ascontiguousarray(rates[s, 0, :m]),
                np.ascontiguousarray(scale2[s, 0, :m]),
                np.ascontiguousarray(noise2[s, :m]),
                spacings,
                per_sensor,
            )
        else:
            kalman._sum_ou_loglik(
                np.ascontiguousarray(y[b, :n].T),
                np.ascontiguousarray(rates[s, :nj, :m]),
                np.ascontiguousarray(scale2[s, :nj, :m]),
                np.ascontiguousarray(noise2[s, :m]),
                spacings,
                steps[: n - 1],
                per_sensor,
            )
        for t in range(n_t):
            out[b, t] = 0.0 + _pairwise_sum(per_sensor[t], 0, m)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sum_ou_variances(
    rates: FloatArray,
    scale2: FloatArray,
    noise2: FloatArray,
    spacings: FloatArray,
    n: int,
    s_out: FloatArray,
    gain_out: FloatArray,
    phi_out: FloatArray,
    logdet_out: FloatArray,
) -> None:
    """The data-free half of :func:`.kalman._sum_ou_loglik` on n complete frames at unit
    steps (what :func:`_per_sensor_logliks` runs it on), for every sensor i and candidate
    spacing t: the innovation variances S -> ``s_out`` [n, m, T], the gains -> ``gain_out``
    [n, J, m, T], the transition -> ``phi_out`` [J, m, T] and the log-determinant ->
    ``logdet_out`` [m, T]. Its operations on its numbers in its order for each (sensor,
    candidate) (the covariance steps are its own, :func:`.kalman._ou_sum_update` and
    :func:`.kalman._ou_sum_predict`), without the mean, which they do not read; the
    candidates of a sensor run side by side, frame by frame (as
    :func:`_variance_recursions`: their divisions overlap instead of waiting on one
    candidate's chain)."""
    nj = rates.shape[0]
    n_t = spacings.shape[0]
    cov = np.empty((n_t, nj, nj))
    phi = np.empty((n_t, nj))
    q = np.empty((n_t, nj))
    prod = np.empty(n_t)
    logdet = np.empty(n_t)
    _, tmp, ph, gain, _, _ = kalman._ou_sum_work(nj)
    for i in range(noise2.shape[0]):
        r = noise2[i]
        for t in range(n_t):
            for a in range(nj):
                for b in range(nj):
                    cov[t, a, b] = 0.0
                cov[t, a, a] = scale2[a, i]
                # the reference's transition of its first (unit) step, computed ahead:
                # it reads the kernel and the spacing only
                phi[t, a], q[t, a] = kalman._ou_step(rates[a, i], scale2[a, i], spacings[t] * 1.0)
                phi_out[a, i, t] = phi[t, a]
            logdet[t] = 0.0
            prod[t] = 1.0
        for k in range(n):
            for t in range(n_t):
                c = cov[t]
                s = kalman._ou_sum_innovation(c, r, ph, nj)
                for a in range(nj):
                    gain[a] = ph[a] / s
                    gain_out[k, a, i, t] = gain[a]
                s_out[k, i, t] = s
                kalman._ou_sum_update(c, ph, gain, r, tmp, nj)
                if k < n - 1:
                    kalman._ou_sum_predict(c, phi[t], q[t], nj)
            # the running product and its flushes, in the reference's order per candidate
            for t in range(n_t):
                prod[t] *= s_out[k, i, t]
                if prod[t] > kalman._PROD_HI or prod[t] < kalman._PROD_LO:
                    logdet[t] += math.log(prod[t])
                    prod[t] = 1.0
        for t in range(n_t):
            logdet_out[i, t] = logdet[t] + math.log(prod[t])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sum_ou_cached_logliks(
    y: FloatArray,
    n: int,
    s: FloatArray,
    gain: FloatArray,
    phi: FloatArray,
    logdet: FloatArray,
    out: FloatArray,
) -> None:
    """Log-likelihoods [B, T] of recordings y [B, N_max, m] (their first n frames,
    centred, complete) from their data-free half (:func:`_sum_ou_variances`: s, gain,
    phi, logdet): the data half of :func:`.kalman._sum_ou_loglik` (pred, innovation,
    quadratic form, mean update and transition in its order, every (sensor, candidate)
    its own chain, the candidates side by side), its per-sensor value, and the sum over
    sensors as numpy sums (:func:`_per_sensor_logliks`): the same bits."""
    nj, m, n_t = phi.shape
    mean = np.empty((nj, m, n_t))
    quad = np.empty((m, n_t))
    per_sensor = np.empty((n_t, m))
    for b in range(y.shape[0]):
        mean[:] = 0.0
        quad[:] = 0.0
        for k in range(n):
            for i in range(m):
                yk = y[b, k, i]
                for t in range(n_t):
                    pred = 0.0
                    for a in range(nj):
                        pred += mean[a, i, t]
                    v = yk - pred
                    quad[i, t] += v * v / s[k, i, t]
                    for a in range(nj):
                        mean[a, i, t] += gain[k, a, i, t] * v
                    if k < n - 1:
                        for a in range(nj):
                            mean[a, i, t] *= phi[a, i, t]
        for t in range(n_t):
            for i in range(m):
                per_sensor[t, i] = -0.5 * (quad[i, t] + logdet[i, t] + n * kalman.LOG_2PI)
            out[b, t] = 0.0 + _pairwise_sum(per_sensor[t], 0, m)


class _TermsCache:
    """The data-free half of the likelihood under per-sensor kernels of several OU terms,
    kept per (kernel, frames, candidates), as :class:`_VarianceCache` keeps it for shared
    kernels: the variances and gains of :func:`.kalman._sum_ou_loglik` do not read the
    frames, so the recordings of one key (a trainer's agents share a calibration, and
    their recordings a few frame counts and coarse spans) run only the data half.

    A row whose candidates are not, bit for bit, those its key was filled with takes
    :func:`_per_sensor_logliks` (so every value is the reference's).
    """

    def __init__(self) -> None:
        self.slots: dict[tuple[int, ...], tuple[FloatArray, ...]] = {}
        self.used = 0

    def _slot(
        self, key: tuple[int, ...], terms: tuple[FloatArray, ...], n: int, grid: FloatArray
    ) -> tuple[FloatArray, ...]:
        """The data-free half of ``key`` (kernel ``terms`` (rates, scale2 [J, m], noise2
        [m]), n frames, candidates ``grid`` [T]), filled where new."""
        slot = self.slots.get(key)
        if slot is not None:
            return slot
        rates, scale2, noise2 = terms
        nj, m = rates.shape
        n_t = grid.size
        floats = n * (nj + 1) * m * n_t
        if self.used + floats > _CACHE_FLOATS:  # full: start again empty
            self.slots, self.used = {}, 0
        slot = (
            grid.copy(),
            np.empty((n, m, n_t)),
            np.empty((n, nj, m, n_t)),
            np.empty((nj, m, n_t)),
            np.empty((m, n_t)),
        )
        _sum_ou_variances(
            rates, scale2, noise2, grid / (n - 1), n, slot[1], slot[2], slot[3], slot[4]
        )
        self.slots[key] = slot
        self.used += floats
        return slot

    def logliks(
        self,
        yc: FloatArray,
        n: IntArray,
        keys: Sequence[tuple[int, ...]],
        terms: Callable[[int], tuple[FloatArray, ...]],
        taus: FloatArray,
        uncached: Callable[[IntArray], FloatArray],
    ) -> FloatArray:
        """Summed log-likelihoods [B, T] of every row b (its first ``n[b]`` frames of
        ``yc``) at its candidates ``taus[b]``, row b of key ``keys[b]`` and kernel
        ``terms(b)`` (rates, scale2 [J, m], noise2 [m]); ``uncached(rows)`` gives those
        of rows whose candidates differ from their slot's."""
        out = np.empty(taus.shape)
        groups: dict[tuple[int, ...], list[int]] = {}
        for b, key in enumerate(keys):
            groups.setdefault(key, []).append(b)
        odd: list[int] = []
        for key, members in groups.items():
            rows = np.array(members, dtype=np.intp)
            first = int(rows[0])
            grid, *half = self._slot(key, terms(first), int(n[first]), taus[first])
            same = (taus[rows] == grid).all(axis=1)
            odd.extend(rows[~same].tolist())
            rows = rows[same]
            if rows.size:
                part = np.empty((rows.size, grid.size))
                s, gain, phi, logdet = half
                _sum_ou_cached_logliks(yc[rows], int(n[first]), s, gain, phi, logdet, part)
                out[rows] = part
        if odd:
            rows = np.array(odd, dtype=np.intp)
            out[rows] = uncached(rows)
        return out
