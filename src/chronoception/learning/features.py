"""How a task state is presented to the linear learner: x(s) in Q(s, a) = w_a^T x(s).

``x = [tone-1 features, tone-2 features, reward features, cue one-hot (Init, Tone,
Interval)]``, D = 3 x 6 + 3 = 21 with the paper's microstimuli.

* Stimulus features (paper eq. (5)): each of the three events of an episode (tone 1,
  tone 2, reward; paper appendix, zeta = 3) deploys its own set. Tone 1's set starts at
  the first tone. Paper Algorithm 1 only *collects data* between the tones, so the
  agent's sense of the time since tone 1 is the timer's estimate ``tau_hat``, available
  at the second tone: in Interval states tone 1's set holds its onset value, and from the
  second tone on it is evaluated at ``tau_hat + (steps since tone 2)`` while tone 2's set
  runs from 0 ("deployed at the perceived time"). The reward set never reaches a state
  the agent acts in (the reward ends the episode); it is kept for the paper's D = 18.
* Cue one-hot: microstimuli are all zero in Init (no event yet), so without a state
  feature every action would have Q = 0 there and Start could not be learnt. The cue is
  what the agent observes (the Gymnasium observation), and tone 1 and tone 2 share the
  Tone indicator: the agent tells them apart by its memory of tone 1, as intended.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from chronoception.representation import StimulusRepresentation, event_features
from chronoception.tasks.interval_timing import CUE_NAMES, Phase, cue_of_phase

from ..arrays import FloatArray

__all__ = ["N_EVENTS", "StatePresentation"]


N_EVENTS = 3  # tone 1, tone 2, reward (paper appendix: zeta = 3)


@dataclass(frozen=True)
class StatePresentation:
    """Builds x(s) from the task phase, its counter and the perceived interval."""

    representation: StimulusRepresentation
    """Stimulus representation of each event (microstimuli, CSC, presence)."""

    @property
    def n_features(self) -> int:
        """D = 3 events x features per event + 3 cue indicators."""
        return N_EVENTS * self.representation.n_features + len(CUE_NAMES)

    def elapsed_since_events(
        self, phase: ArrayLike, counter: ArrayLike, perceived_steps: ArrayLike
    ) -> FloatArray:
        """Agent's elapsed time since tone 1, tone 2 and reward, [..., 3] in task steps.

        NaN = the event has not happened. ``perceived_steps`` = ``tau_hat / step_s``
        (NaN before the second tone).
        """
        phase_a = np.asarray(phase, dtype=np.int64)
        counter_f = np.asarray(counter, dtype=np.float64)
        perceived = np.asarray(perceived_steps, dtype=np.float64)
        in_tone2 = phase_a == int(Phase.TONE2)
        before_tone2 = (phase_a == int(Phase.TONE1)) | (phase_a == int(Phase.INTERVAL))
        since_tone1 = np.where(in_tone2, perceived + counter_f, np.where(before_tone2, 0.0, np.nan))
        since_tone2 = np.where(in_tone2, counter_f, np.nan)
        since_reward = np.full(np.shape(since_tone1), np.nan)
        return np.stack([since_tone1, since_tone2, since_reward], axis=-1)

    def features(
        self, phase: ArrayLike, counter: ArrayLike, perceived_steps: ArrayLike
    ) -> FloatArray:
        """x(s): [..., D] for phases of any shape."""
        elapsed = self.elapsed_since_events(phase, counter, perceived_steps)
        stimulus = event_features(self.representation, elapsed)
        cue = cue_of_phase(phase)
        cue_one_hot = (cue[..., None] == np.arange(len(CUE_NAMES))).astype(np.float64)
        return np.concatenate([stimulus, cue_one_hot], axis=-1)
