"""Stimulus representations for linear TD learning (paper section "From Time to Action").

Every representation maps the *elapsed time since an event* to a feature vector. Time is
measured in **task steps** (one step = ``TaskConfig.step_s`` seconds, 0.3 s in the paper),
may be fractional (a perceived time ``tau_hat / step_s``) and is ``NaN`` (or negative) for
an event that has not happened yet, which gives all-zero features.

Why task steps and not seconds: the paper's trace decay ``xi = 0.9`` is a per-step
constant (Ludvig, Sutton & Kehoe 2008 define the trace recursively, ``h_{t+1} = xi' h_t``
per time step). In steps, the longest interval (8 steps = 2.4 s) lets the trace fall from
1 to ``exp(-0.8) = 0.45``, sweeping four of the six microstimulus centres ``j/m``; in
seconds it would fall only to ``exp(-0.24) = 0.79`` and two centres would carry all the
timing information.

All functions are pure, vectorised over any leading shape of ``elapsed_steps`` and return
``float64`` arrays of shape ``elapsed_steps.shape + (n_features,)``.

A representation's parameters are a config dataclass (:class:`MicrostimuliConfig`,
:class:`CSCConfig`, :class:`PresenceConfig`, registered in :data:`REPRESENTATIONS` as
``"microstimuli"``, ``"csc"`` and ``"presence"``) whose ``build()`` makes the
:class:`StimulusRepresentation` the learner reads features from.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from chronoception.registry import Registry

from ..arrays import FloatArray

__all__ = [
    "REPRESENTATIONS",
    "CSCConfig",
    "MicrostimuliConfig",
    "PresenceConfig",
    "RepresentationConfig",
    "StimulusRepresentation",
    "complete_serial_compound",
    "event_features",
    "microstimuli",
    "presence",
    "trace_height",
]


_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


@dataclass(frozen=True)
class StimulusRepresentation:
    """What the learner needs from a stimulus representation (made by a config's ``build``).

    ``features(elapsed_steps)`` maps times since one event (task steps; NaN = not yet)
    to ``[..., n_features]`` features; ``n_features`` is the count per event.
    """

    n_features: int
    """Number of features one event contributes."""
    function: Callable[[ArrayLike], FloatArray]
    """The pure feature function of one event (e.g. :func:`microstimuli` with the
    config's parameters bound)."""

    def features(self, elapsed_steps: ArrayLike) -> FloatArray:
        """Features of one event at the given elapsed times (task steps)."""
        return self.function(elapsed_steps)


@runtime_checkable
class RepresentationConfig(Protocol):
    """A representation's parameters (a frozen dataclass, every field with a default);
    ``build()`` makes the :class:`StimulusRepresentation`."""

    def build(self) -> StimulusRepresentation: ...


def _as_elapsed(elapsed_steps: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
    elapsed = np.asarray(elapsed_steps, dtype=np.float64)
    present = elapsed >= 0.0  # NaN and negative times compare False: event not yet
    return elapsed, present


def trace_height(elapsed_steps: ArrayLike, decay: float = 0.9) -> FloatArray:
    """Memory-trace height ``h_t = exp(-(1 - xi) t)`` (paper eq. (5); 0 before the event).

    Parameters
    ----------
    elapsed_steps
        Time since the event in task steps; NaN or negative means "not yet" (height 0).
    decay
        The paper's decay parameter ``xi`` in (0, 1]; 0.9 in the paper.
    """
    elapsed, present = _as_elapsed(elapsed_steps)
    height = np.exp(-(1.0 - decay) * np.where(present, elapsed, 0.0))
    return np.where(present, height, 0.0)


def microstimuli(
    elapsed_steps: ArrayLike, n_microstimuli: int = 6, width: float = 0.1, decay: float = 0.9
) -> FloatArray:
    """Microstimuli of one event (paper eq. (5), Ludvig, Sutton & Kehoe 2008).

    ``x(j) = h_t f(h_t, j/m, beta)`` with ``h_t = exp(-(1 - xi) t)`` and
    ``f(h, nu, beta) = exp(-(h - nu)^2 / (2 beta^2)) / sqrt(2 pi)``, ``j = 1..m``.

    Parameters
    ----------
    elapsed_steps
        Time since the event in task steps, any shape; NaN/negative gives zeros.
    n_microstimuli
        ``m``, microstimuli per event (paper: 6).
    width
        ``beta``, width of the Gaussian basis functions in trace-height units (paper: 0.1).
    decay
        ``xi``, trace decay parameter (paper: 0.9).

    Returns
    -------
    numpy.ndarray
        Shape ``elapsed_steps.shape + (n_microstimuli,)``.
    """
    height = trace_height(elapsed_steps, decay)[..., None]
    centres = np.arange(1, n_microstimuli + 1, dtype=np.float64) / n_microstimuli  # nu = j/m
    basis = _INV_SQRT_2PI * np.exp(-((height - centres) ** 2) / (2.0 * width**2))
    features: FloatArray = height * basis  # h = 0 (event not yet) gives exactly 0
    return features


def complete_serial_compound(elapsed_steps: ArrayLike, n_taps: int = 16) -> FloatArray:
    """Complete Serial Compound (tapped delay line; Sutton & Barto 1990, Montague et al. 1996).

    Tap ``j`` (``j = 0..n_taps-1``) is 1 while ``j - 1/2 <= t < j + 1/2``: the nearest whole
    step to a (perceived, fractional) time ``t``. Exact step times land on their own tap
    whatever the rounding of ``tau_hat / step_s``. Beyond the last tap all features are 0.
    """
    elapsed, present = _as_elapsed(elapsed_steps)
    tap = np.floor(np.where(present, elapsed, -1.0) + 0.5)
    taps = np.arange(n_taps, dtype=np.float64)
    features: FloatArray = (present[..., None] & (tap[..., None] == taps)).astype(np.float64)
    return features


def presence(elapsed_steps: ArrayLike) -> FloatArray:
    """Presence representation: a single feature, 1 once the event has happened, else 0.

    It carries no timing information, so it is the control for timing representations.
    """
    _, present = _as_elapsed(elapsed_steps)
    return present[..., None].astype(np.float64)


@dataclass(frozen=True)
class MicrostimuliConfig:
    """Microstimuli (paper eq. (5)); defaults are the paper's appendix values."""

    n_microstimuli: int = 6
    """``m``: microstimuli per event (paper: 6, so 3 events give D = 18)."""
    width: float = 0.1
    """``beta``: width of each Gaussian basis function, in trace-height units (paper: 0.1)."""
    decay: float = 0.9
    """``xi``: trace decay, ``h_t = exp(-(1 - xi) t)`` with t in task steps (paper: 0.9)."""

    def __post_init__(self) -> None:
        if self.n_microstimuli < 1:
            raise ValueError(f"n_microstimuli must be >= 1, got {self.n_microstimuli}")
        if not self.width > 0.0:
            raise ValueError(f"width (beta) must be > 0, got {self.width}")
        if not 0.0 < self.decay <= 1.0:
            raise ValueError(f"decay (xi) must be in (0, 1], got {self.decay}")

    def build(self) -> StimulusRepresentation:
        """``m`` features per event, :func:`microstimuli`."""
        function = functools.partial(
            microstimuli, n_microstimuli=self.n_microstimuli, width=self.width, decay=self.decay
        )
        return StimulusRepresentation(self.n_microstimuli, function)


@dataclass(frozen=True)
class CSCConfig:
    """Complete serial compound (a tapped delay line)."""

    n_taps: int = 16
    """Taps per event, one per task step from the event; 16 covers 4.8 s at 0.3 s steps,
    room for perceived times well beyond the longest interval (2.4 s)."""

    def __post_init__(self) -> None:
        if self.n_taps < 1:
            raise ValueError(f"n_taps must be >= 1, got {self.n_taps}")

    def build(self) -> StimulusRepresentation:
        """``n_taps`` features per event, :func:`complete_serial_compound`."""
        function = functools.partial(complete_serial_compound, n_taps=self.n_taps)
        return StimulusRepresentation(self.n_taps, function)


@dataclass(frozen=True)
class PresenceConfig:
    """Presence: one feature per event, no timing information (the control)."""

    def build(self) -> StimulusRepresentation:
        """One feature per event, :func:`presence`."""
        return StimulusRepresentation(1, presence)


def event_features(representation: StimulusRepresentation, elapsed_steps: ArrayLike) -> FloatArray:
    """Features of several events side by side.

    Parameters
    ----------
    representation
        Any :class:`StimulusRepresentation`.
    elapsed_steps
        Shape ``[..., n_events]``: time since each event (task steps, NaN = not yet).

    Returns
    -------
    numpy.ndarray
        Shape ``[..., n_events * representation.n_features]``, event-major (event 0's
        features first), e.g. D = 3 x 6 = 18 for the paper's microstimuli.
    """
    elapsed = np.asarray(elapsed_steps, dtype=np.float64)
    if elapsed.ndim < 1:
        raise ValueError("'elapsed_steps' must have a trailing events axis, got a scalar")
    features = representation.features(elapsed)
    return features.reshape(*elapsed.shape[:-1], elapsed.shape[-1] * representation.n_features)


#: Every representation the commands and sweeps know by name: ``REPRESENTATIONS.names()``.
REPRESENTATIONS: Registry[RepresentationConfig] = Registry("representation")
REPRESENTATIONS.register("microstimuli", MicrostimuliConfig, "microstimuli, paper eq. (5)")
REPRESENTATIONS.register("csc", CSCConfig, "complete serial compound, a tapped delay line")
REPRESENTATIONS.register("presence", PresenceConfig, "presence, no timing (the control)")
