"""Compiled inner loops shared by the one-agent and the batched trainer.

``linear_q`` sums w_a(j) x(j) in a fixed order (j = 0, 1, ..., D-1), so one agent and K
agents get the same bits. ``td_update`` is the batched form of the reference's three
elementwise numpy lines (eq. (6)); it performs the same IEEE operations in the same
order (numba does not fuse multiply-adds without ``fastmath``), which the equality test
checks.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from ..arrays import FloatArray

__all__ = ["linear_q", "td_update"]


@numba.njit(cache=True)
def _linear_q(weights: FloatArray, features: FloatArray) -> FloatArray:  # pragma: no cover
    n_agents, n_actions, n_features = weights.shape
    q = np.empty((n_agents, n_actions))
    for k in range(n_agents):
        for a in range(n_actions):
            acc = 0.0
            for j in range(n_features):
                acc += weights[k, a, j] * features[k, j]
            q[k, a] = acc
    return q


def linear_q(weights: FloatArray, features: FloatArray) -> FloatArray:
    """Q(s, a) = w_a^T x(s) = sum_j w_a(j) x(j) (paper eq. (5)) for every action.

    Parameters
    ----------
    weights
        [A, D] (one agent) or [K, A, D].
    features
        [D] or [K, D].

    Returns
    -------
    numpy.ndarray
        [A] or [K, A].
    """
    if weights.ndim == 2:
        q: FloatArray = _linear_q(weights[None], features[None])[0]
        return q
    q_all: FloatArray = _linear_q(weights, features)
    return q_all


@numba.njit(cache=True)
def td_update(
    weights: FloatArray,
    traces: FloatArray,
    features: FloatArray,
    action: NDArray[np.int64],
    step_size: FloatArray,
    trace_decay: float,
    cut: NDArray[np.bool_],
) -> None:  # pragma: no cover
    """In place, for each agent k (paper eq. (6)):

    ``e <- gamma eta e`` (or 0 where ``cut``: Watkins), ``e[a_t] <- e[a_t] + x_t``,
    ``w <- w + (alpha delta) e`` with ``step_size[k] = alpha delta_k``.
    """
    n_agents, n_actions, n_features = weights.shape
    for k in range(n_agents):
        decay = 0.0 if cut[k] else trace_decay
        step = step_size[k]
        taken = action[k]
        for a in range(n_actions):
            if a == taken:
                for j in range(n_features):
                    e = decay * traces[k, a, j] + features[k, j]
                    traces[k, a, j] = e
                    weights[k, a, j] += step * e
            else:
                for j in range(n_features):
                    e = decay * traces[k, a, j]
                    traces[k, a, j] = e
                    weights[k, a, j] += step * e
