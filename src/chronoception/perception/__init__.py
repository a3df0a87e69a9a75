"""From Sensing to Time: elapsed time perceived from how much the sensed world changed.

>>> from chronoception.perception import OUKernel, log_likelihood, calibrate, estimate_elapsed_time
"""

from .calibration import Calibration, Calibrator, calibrate, concatenate_recordings
from .clocks import CountingClock, IdealClock
from .estimation import (
    ElapsedTimeEstimate,
    GaussianPrior,
    LogUniformPrior,
    PosteriorSummary,
    TabulatedPrior,
    UniformPrior,
    estimate_elapsed_time,
    fisher_information,
    parse_prior,
)
from .kernel_families import (
    KERNEL_FAMILIES,
    KernelFamily,
    get_kernel_family,
    kernel_from_spec,
    register_kernel_family,
)
from .kernels import (
    Matern32Kernel,
    OUKernel,
    OUSumKernel,
    StateSpaceKernel,
    SumKernel,
    kernel_from_dict,
)
from .likelihood import log_likelihood
from .motion import command_arc
from .sampling import nearest_frames, nearest_frames_in_time
from .scan_change import (
    ScanChangeCalibration,
    ScanChangeCalibrator,
    calibrate_scan_change,
    estimate_elapsed_time_from_scans,
)
from .scan_matching import BeamGeometry, match_scans
from .spacing import FrameSpacing, UnevenSpacingWarning, frame_spacing
from .streaming import ElapsedTimeTracker
from .terms import Matern32Term, OUTerm, Term

__all__ = [
    "KERNEL_FAMILIES",
    "BeamGeometry",
    "Calibration",
    "Calibrator",
    "CountingClock",
    "ElapsedTimeEstimate",
    "ElapsedTimeTracker",
    "FrameSpacing",
    "GaussianPrior",
    "IdealClock",
    "KernelFamily",
    "LogUniformPrior",
    "Matern32Kernel",
    "Matern32Term",
    "OUKernel",
    "OUSumKernel",
    "OUTerm",
    "PosteriorSummary",
    "ScanChangeCalibration",
    "ScanChangeCalibrator",
    "StateSpaceKernel",
    "SumKernel",
    "TabulatedPrior",
    "Term",
    "UnevenSpacingWarning",
    "UniformPrior",
    "calibrate",
    "calibrate_scan_change",
    "command_arc",
    "concatenate_recordings",
    "estimate_elapsed_time",
    "estimate_elapsed_time_from_scans",
    "fisher_information",
    "frame_spacing",
    "get_kernel_family",
    "kernel_from_dict",
    "kernel_from_spec",
    "log_likelihood",
    "match_scans",
    "nearest_frames",
    "nearest_frames_in_time",
    "parse_prior",
    "register_kernel_family",
]
