"""Stimulus representations: Microstimuli (paper eq. (5)), Complete Serial Compound, presence.

All take the elapsed time since an event in task steps (fractional allowed, NaN = the event
has not happened) and return features; see :mod:`chronoception.representation.stimuli`.
"""

from chronoception.representation.stimuli import (
    CompleteSerialCompound,
    Microstimuli,
    Presence,
    StimulusRepresentation,
    complete_serial_compound,
    event_features,
    microstimuli,
    presence,
    trace_height,
)

__all__ = [
    "CompleteSerialCompound",
    "Microstimuli",
    "Presence",
    "StimulusRepresentation",
    "complete_serial_compound",
    "event_features",
    "microstimuli",
    "presence",
    "trace_height",
]
