"""Stimulus representations: Microstimuli (paper eq. (5)), Complete Serial Compound, presence.

All take the elapsed time since an event in task steps (fractional allowed, NaN = the event
has not happened) and return features; see :mod:`chronoception.representation.stimuli`.
Each is a config dataclass registered by name in :data:`REPRESENTATIONS` whose
``build()`` makes the :class:`StimulusRepresentation` the learner uses.
"""

# the module's ``__all__`` is the package's: one list of the public names
from chronoception.representation.stimuli import *
