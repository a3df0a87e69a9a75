"""The package's JSON files with a format tag (calibrations): what every one of them does.

A class with a ``to_dict()`` whose ``"format"`` is :attr:`JsonFormat.FORMAT` and a
``from_dict(data)`` inherits :meth:`~JsonFormat.to_json`, :meth:`~JsonFormat.from_json`
and the one-line format check :meth:`~JsonFormat.check_format` its ``from_dict`` starts
with. This module is a bottom layer: it imports nothing of the package.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from typing import Any, ClassVar, TypeVar

__all__ = ["JsonFormat"]

_T = TypeVar("_T", bound="JsonFormat")


class JsonFormat(ABC):
    """Base: JSON text of ``to_dict()`` and back, and the check of the format tag."""

    #: the ``"format"`` tag of the files, e.g. ``"chronoception.calibration/1"``
    FORMAT: ClassVar[str]
    #: what a file is, for the error on another format ("chronoception calibration")
    FORMAT_NAME: ClassVar[str]

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready content, with ``"format": FORMAT``."""

    @classmethod
    @abstractmethod
    def from_dict(cls: type[_T], data: dict[str, Any]) -> _T:
        """The object of a :meth:`to_dict`; starts with :meth:`check_format`."""

    def to_json(self, indent: int | None = 2) -> str:
        """Serialise to JSON (see :meth:`from_json`)."""
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_json(cls: type[_T], text: str) -> _T:
        """Parse :meth:`to_json` output; raises ``ValueError`` on anything else."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(
                f"calibration is not valid JSON: {exc.msg} (line {exc.lineno})"
            ) from None
        return cls.from_dict(data)

    @classmethod
    def check_format(cls, data: Any) -> None:
        """``ValueError`` in one line unless ``data`` is a dict with this class's format tag."""
        if not isinstance(data, dict) or data.get("format") != cls.FORMAT:
            raise ValueError(f"not a {cls.FORMAT_NAME} (expected format {cls.FORMAT!r})")
