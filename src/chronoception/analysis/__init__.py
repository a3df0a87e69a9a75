"""Analysis: psychometric curves, their fits, and the comparison with the mice."""

from .psychometric import (
    PsychometricCurve,
    PsychometricFit,
    fit_cumulative_gaussian,
    load_mouse_reference,
    psychometric_curve,
    rmse_at_reference,
)

__all__ = [
    "PsychometricCurve",
    "PsychometricFit",
    "fit_cumulative_gaussian",
    "load_mouse_reference",
    "psychometric_curve",
    "rmse_at_reference",
]
