"""numpy's standard normals drawn inside compiled loops, bit for bit.

A world's generator is ``np.random.default_rng(seed)``: a PCG64 bit generator under
numpy's ziggurat (``Generator.standard_normal``). :func:`standard_normal` is that draw
in numba on a PCG64 state held as four unsigned 64-bit words (state high, low,
increment high, low; :func:`pcg64_states`): the 128-bit LCG step and XSL-RR output of
numpy's ``pcg64_random_r``, then numpy's ``random_standard_normal`` (its first test
decides 98.5 % of draws; the wedges and the tail take its further uniforms and the same
libm ``exp`` and ``log1p``), with the ziggurat tables numba copied from numpy. So a
compiled loop draws the numbers the generator would, in the same order, without a call
per number or a buffer (:class:`~.batch.OUWorldBatch` steps K worlds this way).
:func:`compiled_normals_match` checks the draws against numpy's once per process; a
caller that gets False keeps numpy's own generators.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic
from numpy.typing import NDArray

__all__ = ["compiled_normals_match", "pcg64_states", "standard_normal"]

try:  # numba's copy of numpy's ziggurat_constants.h (numba.np.random, numba >= 0.56)
    from numba.np.random._constants import (
        fi_double,
        ki_double,
        wi_double,
        ziggurat_nor_inv_r,
        ziggurat_nor_r,
    )

    _KI = np.asarray(ki_double).astype(np.uint64)
    _WI = np.asarray(wi_double, dtype=np.float64)
    _FI = np.asarray(fi_double, dtype=np.float64)
    _NOR_R, _NOR_INV_R = float(ziggurat_nor_r), float(ziggurat_nor_inv_r)
except ImportError:  # pragma: no cover - then compiled_normals_match() is False
    _KI = np.zeros(256, dtype=np.uint64)
    _WI = np.zeros(256)
    _FI = np.zeros(256)
    _NOR_R = _NOR_INV_R = math.nan

#: PCG64's 128-bit multiplier (numpy's PCG_DEFAULT_MULTIPLIER_128)
_MULTIPLIER = (2549297995355413924 << 64) | 4865540595714422341
_MASK64 = (1 << 64) - 1


def _lcg_typing(typingctx: Any, hi: Any, lo: Any, inc_hi: Any, inc_lo: Any) -> Any:
    """state * multiplier + increment mod 2^128, on (high, low) words: one 128-bit
    multiply and add in LLVM (numba has no 128-bit integers)."""
    u64 = types.uint64
    sig = types.UniTuple(u64, 2)(u64, u64, u64, u64)  # type: ignore[no-untyped-call]

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i128, i64 = ir.IntType(128), ir.IntType(64)
        shift = ir.Constant(i128, 64)

        def joined(high: Any, low: Any) -> Any:
            return builder.or_(
                builder.shl(builder.zext(high, i128), shift), builder.zext(low, i128)
            )

        state = joined(args[0], args[1])
        stepped = builder.add(builder.mul(state, ir.Constant(i128, _MULTIPLIER)), joined(*args[2:]))
        high = builder.trunc(builder.lshr(stepped, shift), i64)
        return context.make_tuple(
            builder, signature.return_type, [high, builder.trunc(stepped, i64)]
        )

    return sig, codegen


#: the step as compiled code calls it (a numba intrinsic)
_lcg_step: Any = intrinsic(_lcg_typing)


@numba.njit(inline="always")
def _next_uint64(
    hi: np.uint64, lo: np.uint64, inc_hi: np.uint64, inc_lo: np.uint64
) -> tuple[np.uint64, np.uint64, np.uint64]:
    """numpy's ``pcg64_random_r``: step, then the XSL-RR output; (output, hi, lo)."""
    hi, lo = _lcg_step(hi, lo, inc_hi, inc_lo)
    x = hi ^ lo
    rot = hi >> np.uint64(58)
    return (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63))), hi, lo


@numba.njit(inline="always")
def _next_double(
    hi: np.uint64, lo: np.uint64, inc_hi: np.uint64, inc_lo: np.uint64
) -> tuple[float, np.uint64, np.uint64]:
    """numpy's PCG64 ``next_double``: the top 53 bits over 2^53."""
    r, hi, lo = _next_uint64(hi, lo, inc_hi, inc_lo)
    return np.float64(r >> np.uint64(11)) * (1.0 / 9007199254740992.0), hi, lo


@numba.njit(inline="always")
def _layer(r: np.uint64) -> tuple[Any, np.uint64, Any]:
    """The ziggurat's layer, |x| bits and x of one 64-bit draw (numpy's first step)."""
    idx = np.intp(r & np.uint64(0xFF))
    r >>= np.uint64(8)
    rabs = (r >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
    x = np.float64(rabs) * _WI[idx]
    if r & np.uint64(1):
        x = -x
    return idx, rabs, x


@numba.njit(cache=True, nogil=True)
def _rejected(
    hi: np.uint64,
    lo: np.uint64,
    inc_hi: np.uint64,
    inc_lo: np.uint64,
    idx: Any,
    rabs: np.uint64,
    x: Any,
) -> tuple[float, np.uint64, np.uint64]:
    """numpy's ``random_standard_normal`` after a first draw outside its layer's
    rectangle: the tail (layer 0) or a wedge test, and on to further draws."""
    while True:
        if idx == 0:
            while True:
                u, hi, lo = _next_double(hi, lo, inc_hi, inc_lo)
                xx = -_NOR_INV_R * math.log1p(-u)
                u, hi, lo = _next_double(hi, lo, inc_hi, inc_lo)
                yy = -math.log1p(-u)
                if yy + yy > xx * xx:
                    if (rabs >> np.uint64(8)) & np.uint64(1):
                        return -(_NOR_R + xx), hi, lo
                    return _NOR_R + xx, hi, lo
        u, hi, lo = _next_double(hi, lo, inc_hi, inc_lo)
        if (_FI[idx - 1] - _FI[idx]) * u + _FI[idx] < math.exp(-0.5 * x * x):
            return x, hi, lo
        r, hi, lo = _next_uint64(hi, lo, inc_hi, inc_lo)
        idx, rabs, x = _layer(r)
        if rabs < _KI[idx]:
            return x, hi, lo


@numba.njit(inline="always")
def standard_normal(
    hi: np.uint64, lo: np.uint64, inc_hi: np.uint64, inc_lo: np.uint64
) -> tuple[float, np.uint64, np.uint64]:
    """The next ``Generator.standard_normal()`` of the PCG64 state (hi, lo, inc_hi,
    inc_lo): (x, new hi, new lo). Compiled code only (numba)."""
    r, hi, lo = _next_uint64(hi, lo, inc_hi, inc_lo)
    idx, rabs, x = _layer(r)
    if rabs < _KI[idx]:
        return x, hi, lo
    return _rejected(hi, lo, inc_hi, inc_lo, idx, rabs, x)


def pcg64_states(generators: Sequence[np.random.Generator]) -> NDArray[np.uint64] | None:
    """The PCG64 states of ``generators`` as rows [K, 4] (state high, low, increment
    high, low), or None unless every one is a distinct numpy PCG64 generator."""
    if len({id(g) for g in generators}) != len(generators):
        return None
    out = np.empty((len(generators), 4), dtype=np.uint64)
    for k, g in enumerate(generators):
        if type(g) is not np.random.Generator or type(g.bit_generator) is not np.random.PCG64:
            return None
        s = g.bit_generator.state["state"]
        out[k] = (s["state"] >> 64, s["state"] & _MASK64, s["inc"] >> 64, s["inc"] & _MASK64)
    return out


@numba.njit(cache=True, nogil=True)
def _fill(states: NDArray[np.uint64], out: NDArray[np.float64]) -> None:
    """Row k of ``out`` [K, n]: the next n normals of state k (states move on)."""
    for k in range(out.shape[0]):
        hi, lo, inc_hi, inc_lo = states[k, 0], states[k, 1], states[k, 2], states[k, 3]
        for j in range(out.shape[1]):
            out[k, j], hi, lo = standard_normal(hi, lo, inc_hi, inc_lo)
        states[k, 0], states[k, 1] = hi, lo


@functools.cache
def compiled_normals_match() -> bool:
    """Whether :func:`standard_normal` draws numpy's numbers here (checked once: 30,000
    draws of each of 4 seeds, which take the tail and the wedges, and the states after)."""
    generators = [np.random.default_rng(seed) for seed in range(4)]
    states = pcg64_states(generators)
    if states is None or not math.isfinite(_NOR_R):
        return False
    got = np.empty((len(generators), 30_000))
    _fill(states, got)
    want = np.stack([g.standard_normal(got.shape[1]) for g in generators])
    after = pcg64_states(generators)
    return bool(np.array_equal(got, want) and after is not None and np.array_equal(states, after))
