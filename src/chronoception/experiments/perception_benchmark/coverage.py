"""How the benchmark's 95 % intervals cover, read by their standard errors.

A cell's coverage from n windows is a binomial share: at 60 windows its standard error
at 0.95 is 0.028, so a band such as 0.90-0.97 is -1.8 to +0.7 standard errors wide and
an exactly calibrated interval falls outside it in about one cell in five.  This module
says, from the rows alone, what a flat band cannot: per estimator, the matched cells'
coverage pooled over the worlds at each interval (binomial standard error, and how many
of those it lies from 0.95), how many matched cells fall in the band against how many an
exactly calibrated interval would put there, which cells (and which worlds, their
intervals pooled) lie outside the band by more than chance allows (an exact binomial
test at each of its ends), and which held-out cells fall below their floor, by how many
of their own (bootstrap) standard errors and with what chance at the floor.

The exact tests take a cell's windows as independent.  Windows cut from one run are no
more alike than others in the benchmark (a design effect of about 0.9, README), so the
binomial is the strict reading: a spread between runs would only widen what chance
allows.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from typing import Any

__all__ = [
    "BEYOND_CHANCE",
    "HELD_OUT_FLOOR",
    "MATCHED_BAND",
    "binomial_tail",
    "coverage_summary",
    "share_in_band_if_exact",
]

#: the band a matched cell's 95 % coverage is asked to fall in
MATCHED_BAND: tuple[float, float] = (0.90, 0.97)
#: the least coverage a held-out cell is asked for
HELD_OUT_FLOOR: float = 0.85
#: a coverage lies beyond a bound by more than chance when an exact binomial test at
#: that bound gives less than this (one-sided, each cell or world on its own: no
#: allowance for testing many, the strict reading)
BEYOND_CHANCE: float = 0.05
_NOMINAL = 0.95
# a coverage is k / n: compare with the band's ends up to rounding
_TOL = 1e-9


def _number(value: Any) -> float:
    """A row's statistic as a float (NaN for a missing one: rows read back from the JSON
    carry NaN as null)."""
    return math.nan if value is None else float(value)


def share_in_band_if_exact(n: int, band: tuple[float, float] = MATCHED_BAND) -> float:
    """P(lo <= X / n <= hi) for X ~ Binomial(n, 0.95): the chance that an exactly
    calibrated 95 % interval's coverage over n independent windows lands in ``band``."""
    if n <= 0:
        return math.nan
    lo, hi = band
    total = 0.0
    for k in range(n + 1):
        if lo - _TOL <= k / n <= hi + _TOL:
            total += math.comb(n, k) * _NOMINAL**k * (1.0 - _NOMINAL) ** (n - k)
    return total


def binomial_tail(k: int, n: int, p: float, upper: bool) -> float:
    """P(X >= k) (``upper``) or P(X <= k) for X ~ Binomial(n, p), summed exactly in log
    space (stable for the benchmark's pooled counts of thousands of windows)."""
    if not (0 <= k <= n and 0.0 < p < 1.0):
        raise ValueError(f"need 0 <= k <= n and 0 < p < 1, got k={k}, n={n}, p={p}")
    ks = range(k, n + 1) if upper else range(0, k + 1)
    log_p, log_q = math.log(p), math.log1p(-p)
    logs = [
        math.lgamma(n + 1)
        - math.lgamma(j + 1)
        - math.lgamma(n - j + 1)
        + j * log_p
        + (n - j) * log_q
        for j in ks
    ]
    top = max(logs)
    return min(1.0, math.exp(top) * math.fsum(math.exp(v - top) for v in logs))


def _covered(cells: Sequence[dict[str, Any]]) -> tuple[int, int]:
    """The windows covered and estimated in ``cells`` (a coverage is k / n_trials)."""
    n = sum(int(r["n_trials"]) for r in cells)
    k = sum(round(float(r["coverage95"]) * int(r["n_trials"])) for r in cells)
    return k, n


def _band_test(k: int, n: int) -> dict[str, float]:
    """Exact one-sided chances of a coverage k / n at least this high were the truth the
    band's top, and at least this low were it the band's bottom."""
    lo, hi = MATCHED_BAND
    return {
        "p_above_band": binomial_tail(k, n, hi, upper=True),
        "p_below_band": binomial_tail(k, n, lo, upper=False),
    }


def _beyond_chance(test: dict[str, float]) -> bool:
    return min(test["p_above_band"], test["p_below_band"]) < BEYOND_CHANCE


def _pooled(cells: Sequence[dict[str, Any]], band: bool) -> list[dict[str, float]]:
    """Per interval: the cells' windows pooled (coverage, windows, binomial se at 0.95,
    distance from 0.95 in those se) and ``cell_se``, the standard error of the cells'
    mean coverage from their spread (sd over cells / sqrt(cells); NaN for one cell): where
    the cells are different worlds, the between-world variation the binomial se leaves
    out; with ``band``, the exact tests at the band's ends (``p_above_band``,
    ``p_below_band``)."""
    out = []
    for tau in sorted({float(r["true_s"]) for r in cells}):
        at = [r for r in cells if float(r["true_s"]) == tau and r["n_trials"] > 0]
        covered, n = _covered(at)
        if n == 0:
            continue
        se = math.sqrt(_NOMINAL * (1.0 - _NOMINAL) / n)
        share = covered / n
        cov = [float(r["coverage95"]) for r in at]
        spread = statistics.stdev(cov) / math.sqrt(len(cov)) if len(cov) > 1 else math.nan
        out.append(
            {
                "true_s": tau,
                "cells": len(at),
                "windows": n,
                "coverage95": share,
                "binomial_se": se,
                "z_from_nominal": (share - _NOMINAL) / se,
                "cell_se": spread,
            }
            | (_band_test(covered, n) if band else {})
        )
    return out


def _matched_tests(matched: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The matched cells, and each world's cells pooled, that lie outside the band by
    more than chance (:data:`BEYOND_CHANCE`), with their exact tests."""
    cells = []
    for r in matched:
        k, n = _covered([r])
        test = _band_test(k, n)
        if _beyond_chance(test):
            cells.append(
                {"variant": r["variant"], "true_s": float(r["true_s"]), "coverage95": k / n} | test
            )
    worlds = []
    for name in dict.fromkeys(r["variant"] for r in matched):
        k, n = _covered([r for r in matched if r["variant"] == name])
        worlds.append({"variant": name, "windows": n, "coverage95": k / n} | _band_test(k, n))
    return {
        "beyond_chance": cells,
        "worlds": worlds,
        "worlds_beyond_chance": [w["variant"] for w in worlds if _beyond_chance(w)],
    }


def coverage_summary(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per estimator (the counting clock has no interval and is left out): the matched
    cells against :data:`MATCHED_BAND` and the held-out cells against
    :data:`HELD_OUT_FLOOR` (rows as :attr:`.run.BenchmarkResult.rows`).

    Returns
    -------
    dict
        ``{estimator: {"matched": {...}, "held_out": {...}}}``.  ``matched``: ``cells``,
        ``in_band``, ``above``, ``below``, ``in_band_if_exact`` (the number an exactly
        calibrated interval would put in the band, from each cell's windows, taken as
        independent), ``pooled`` (per interval: ``true_s``, ``cells``, ``windows``,
        ``coverage95``, ``binomial_se``, ``z_from_nominal``, ``cell_se``,
        ``p_above_band``, ``p_below_band``: the exact binomial chance of a coverage at
        least this high were the truth the band's top, at least this low were it its
        bottom), ``beyond_chance`` (the cells with either chance below
        :data:`BEYOND_CHANCE`: ``variant``, ``true_s``, ``coverage95`` and the two
        chances), ``worlds`` (per world, its cells' windows pooled: ``variant``,
        ``windows``, ``coverage95`` and the two chances) and ``worlds_beyond_chance``
        (their names).  ``held_out``: ``cells``, ``at_least_floor``, ``below`` (each such
        cell: ``variant``, ``calibrated_on``, ``true_s``, ``coverage95``,
        ``coverage95_boot_se``, ``se_below_floor``, NaN where that standard error is 0,
        and ``p_at_floor``, the exact chance of a coverage this low at the floor),
        ``below_beyond_chance`` (how many of them have ``p_at_floor`` below
        :data:`BEYOND_CHANCE`) and ``pooled`` (as the matched cells', without the band's
        tests; the held-out worlds' windows together: how the intervals cover a world
        they were not calibrated in, on average over the benchmark's, ``cell_se`` its
        standard error across worlds).  Cells with no
        window estimated are not counted.
    """
    lo, hi = MATCHED_BAND
    out: dict[str, dict[str, Any]] = {}
    for name in dict.fromkeys(r["estimator"] for r in rows):
        if name == "counting":
            continue
        cells = [
            r
            for r in rows
            if r["estimator"] == name
            and r["n_trials"] > 0
            and math.isfinite(_number(r["coverage95"]))
        ]
        matched = [r for r in cells if r["matched"]]
        held = [r for r in cells if not r["matched"]]
        cov = [float(r["coverage95"]) for r in matched]
        below = []
        for r in held:
            if float(r["coverage95"]) < HELD_OUT_FLOOR - _TOL:
                se = _number(r["coverage95_boot_se"])
                below.append(
                    {
                        "variant": r["variant"],
                        "calibrated_on": r["calibrated_on"],
                        "true_s": float(r["true_s"]),
                        "coverage95": float(r["coverage95"]),
                        "coverage95_boot_se": se,
                        "se_below_floor": (
                            (HELD_OUT_FLOOR - float(r["coverage95"])) / se
                            if se > 0 and math.isfinite(se)
                            else math.nan
                        ),
                        "p_at_floor": binomial_tail(*_covered([r]), HELD_OUT_FLOOR, upper=False),
                    }
                )
        out[name] = {
            "matched": {
                "cells": len(matched),
                "in_band": sum(lo - _TOL <= c <= hi + _TOL for c in cov),
                "above": sum(c > hi + _TOL for c in cov),
                "below": sum(c < lo - _TOL for c in cov),
                "in_band_if_exact": sum(
                    share_in_band_if_exact(int(r["n_trials"])) for r in matched
                ),
                "pooled": _pooled(matched, band=True),
            }
            | _matched_tests(matched),
            "held_out": {
                "cells": len(held),
                "at_least_floor": len(held) - len(below),
                "below": below,
                "below_beyond_chance": sum(b["p_at_floor"] < BEYOND_CHANCE for b in below),
                "pooled": _pooled(held, band=False),
            },
        }
    return out
