"""Training output: episode and TD-error tables, final weights; Parquet writing."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from chronoception.io.atomic import atomic_path
from chronoception.tasks.interval_timing import PHASE_NAMES, Action

__all__ = [
    "CHOICE_NAMES",
    "EPISODE_COLUMNS",
    "TD_COLUMNS",
    "TrainingResult",
    "choice_names",
    "empty_td_table",
    "episode_table",
    "phase_names",
    "td_table",
    "write_parquet",
]

#: Episode table columns, in order.
EPISODE_COLUMNS: tuple[str, ...] = (
    "agent",
    "episode",
    "interval_s",
    "perceived_interval_s",
    "choice",
    "points",
    "epsilon",
    "n_steps",
)
#: TD-error table columns, in order.
TD_COLUMNS: tuple[str, ...] = ("agent", "episode", "step", "td_error", "state")

CHOICE_NAMES: dict[int, str] = {-1: "", int(Action.SHORT): "short", int(Action.LONG): "long"}


def choice_names(codes: NDArray[np.int64]) -> NDArray[np.str_]:
    """Choice codes (-1, Action.SHORT, Action.LONG) as "", "short", "long"."""
    lookup = np.array(["", "", "short", "long"])
    return lookup[np.where(codes < 0, 0, codes)]


def phase_names(codes: NDArray[np.int64]) -> NDArray[np.str_]:
    """Phase codes as "init", "tone1", "interval", "tone2"."""
    return np.array(PHASE_NAMES)[codes]


#: dtype of every numeric column (``choice`` and ``state`` are stored as names)
_DTYPES: dict[str, type[np.generic]] = {
    "agent": np.int64,
    "episode": np.int64,
    "interval_s": np.float64,
    "perceived_interval_s": np.float64,
    "points": np.int64,
    "epsilon": np.float64,
    "n_steps": np.int64,
    "step": np.int64,
    "td_error": np.float64,
}


def _table(
    names: tuple[str, ...], columns: tuple[NDArray[np.generic], ...]
) -> dict[str, NDArray[np.generic]]:
    """Columns under their names, each in its dtype; choice and phase codes as names."""
    table: dict[str, NDArray[np.generic]] = {}
    for name, column in zip(names, columns, strict=True):
        if name == "choice":
            table[name] = choice_names(column.astype(np.int64))
        elif name == "state":
            table[name] = phase_names(column.astype(np.int64))
        else:
            table[name] = column.astype(_DTYPES[name])
    return table


def episode_table(*columns: NDArray[np.generic]) -> dict[str, NDArray[np.generic]]:
    """The episode table from its columns in the order of ``EPISODE_COLUMNS`` (``choice``
    as codes)."""
    return _table(EPISODE_COLUMNS, columns)


def td_table(*columns: NDArray[np.generic]) -> dict[str, NDArray[np.generic]]:
    """The TD-error table from its columns in the order of ``TD_COLUMNS`` (``state`` as
    phase codes)."""
    return _table(TD_COLUMNS, columns)


def empty_td_table() -> dict[str, NDArray[np.generic]]:
    """A TD-error table with no rows (TD errors not recorded)."""
    empty = np.zeros(0, dtype=np.int64)
    return td_table(empty, empty, empty, np.zeros(0, dtype=np.float64), empty)


@dataclass
class TrainingResult:
    """What :func:`~chronoception.learning.train` returns.

    Attributes
    ----------
    episodes : dict of numpy arrays
        One row per episode of every agent, agent-major then in episode order, with the
        columns of ``EPISODE_COLUMNS``: ``agent``, ``episode`` (0-based), ``interval_s``
        (true), ``perceived_interval_s`` (NaN if the second tone was never reached),
        ``choice`` ("short"/"long" pressed in the response window, else ""), ``points``
        (0-4, paper tab:points), ``epsilon`` (at the episode's first step), ``n_steps``.
    td_errors : dict of numpy arrays
        One row per time step (empty if not recorded): ``agent``, ``episode``, ``step``
        (0-based within the episode), ``td_error`` (delta_t, paper eq. (6)), ``state``
        (task phase of s_t: "init", "tone1", "interval", "tone2"; the reward-time step is
        the one in "tone2" that ends the episode).
    weights : numpy.ndarray
        Final weights [K, A, D] (A = 4 actions, D features).
    """

    episodes: dict[str, NDArray[np.generic]]
    td_errors: dict[str, NDArray[np.generic]]
    weights: NDArray[np.float64]

    @property
    def n_agents(self) -> int:
        """K."""
        return int(self.weights.shape[0])

    def episodes_table(self) -> pa.Table:
        """The episodes as a pyarrow Table."""
        return pa.table({name: self.episodes[name] for name in EPISODE_COLUMNS})

    def td_errors_table(self) -> pa.Table:
        """The TD errors as a pyarrow Table (``state`` dictionary-encoded)."""
        columns: dict[str, pa.Array] = {
            name: pa.array(self.td_errors[name]) for name in TD_COLUMNS if name != "state"
        }
        columns["state"] = pa.array(self.td_errors["state"]).dictionary_encode()
        return pa.table({name: columns[name] for name in TD_COLUMNS})


def write_parquet(result: TrainingResult, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write ``episodes.parquet`` and ``td_errors.parquet`` into ``out_dir`` atomically.

    Returns the paths written, keyed by table name.
    """
    directory = Path(out_dir)
    directory.mkdir(parents=True, exist_ok=True)
    paths = {
        "episodes": directory / "episodes.parquet",
        "td_errors": directory / "td_errors.parquet",
    }
    for name, table in (("episodes", result.episodes_table), ("td_errors", result.td_errors_table)):
        with atomic_path(paths[name]) as tmp:  # whole or not at all, flushed to disk
            pq.write_table(table(), tmp)
    return paths
