"""Atomic writes: the target either keeps its old content or gets the new content whole.

Every output of the package goes through this module: files through :func:`atomic_path`
(:func:`atomic_write_text`, :func:`atomic_write_bytes`), directories built whole, such as
a ROS 2 bag, through :func:`atomic_directory`.

Everything is written to a temporary file in the *same directory* as the target (so the
final :func:`os.replace` is a rename within one file system, which is atomic on POSIX and
Windows) and renamed onto the target only once writing has finished. On any exception,
including :class:`KeyboardInterrupt`, the temporary file is removed and the target is left
untouched, so a failed write never leaves partial output behind.

Details:

* The temporary file is ``.<name>.<random>.tmp`` next to the target. It is created empty
  (exclusively, so concurrent writers never share one) before the body runs.
* A new file gets the usual permissions (``0o666`` minus the umask); replacing an existing
  file keeps that file's permission bits.
* The data is flushed to disk (``fsync``) before the rename and the directory entry after
  it, so a crash right after the write cannot leave an empty or truncated file.
* The parent directory must already exist (it is not created); a missing directory raises
  :class:`FileNotFoundError` before anything is written. A target that is a symlink is
  replaced by a regular file (the link itself is replaced, not the file it points to).
* A directory is built inside a hidden sibling ``.<name>.<random>.tmp/``, every file in it
  and the directory itself flushed, then renamed onto a target that must not exist (a
  rename cannot replace a non-empty directory atomically, so nothing is ever overwritten).
"""

from __future__ import annotations

import os
import secrets
import shutil
import stat
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

__all__ = ["atomic_directory", "atomic_path", "atomic_write_bytes", "atomic_write_text"]

StrPath = str | os.PathLike[str]

_MAX_NAME_STEM = 100  # keep ``.<name>.<random>.tmp`` well below the usual 255-byte limit


def _check_parent(target: Path) -> None:
    """Refuse ``target`` when its directory does not exist (outputs never create one).

    Raises
    ------
    FileNotFoundError
        If ``target.parent`` is not an existing directory.
    """
    parent = target.parent
    if not parent.is_dir():
        raise FileNotFoundError(
            f"cannot write '{target}': directory '{parent}' does not exist (create it first)"
        )


def _check_target(target: Path) -> None:
    _check_parent(target)
    if target.is_dir():
        raise IsADirectoryError(f"cannot write '{target}': it is a directory, expected a file")


def _temp_name(target: Path) -> Path:
    """A fresh hidden sibling name of ``target``, ``.<name>.<random>.tmp`` (not created)."""
    return target.with_name(f".{target.name[:_MAX_NAME_STEM]}.{secrets.token_hex(4)}.tmp")


def _create_temp(target: Path) -> Path:
    """Create an empty, exclusively-owned temporary file next to ``target``."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    while True:
        tmp = _temp_name(target)
        try:
            fd = os.open(tmp, flags, 0o666)  # the umask applies, as for an ordinary new file
        except FileExistsError:  # pragma: no cover - 32 random bits collided
            continue
        try:
            if target.exists():
                os.chmod(tmp, stat.S_IMODE(target.stat().st_mode))
        except BaseException:
            os.close(fd)
            with suppress(OSError):
                tmp.unlink()
            raise
        os.close(fd)
        return tmp


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDWR | getattr(os, "O_BINARY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(directory: Path) -> None:
    """Flush every regular file below ``directory``, each subdirectory, then ``directory``."""
    for entry in directory.iterdir():
        mode = entry.lstat().st_mode
        if stat.S_ISREG(mode):
            _fsync_file(entry)
        elif stat.S_ISDIR(mode):
            _fsync_tree(entry)
    _fsync_dir(directory)


def _fsync_dir(path: Path) -> None:
    """Persist a rename (POSIX only; a no-op where directories cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - Windows
        return
    try:
        with suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: StrPath) -> Iterator[Path]:
    """Write a file atomically through a temporary path.

    Parameters
    ----------
    path : str or os.PathLike
        The file to create or replace. Its directory must exist.

    Yields
    ------
    pathlib.Path
        An empty temporary file in the same directory as ``path``. Write the complete new
        content to it (opening it again for writing is fine); when the ``with`` block ends
        normally it is renamed onto ``path`` with :func:`os.replace`.

    Raises
    ------
    FileNotFoundError
        If the directory of ``path`` does not exist (nothing is written).
    IsADirectoryError
        If ``path`` is an existing directory (nothing is written).

    Notes
    -----
    If the block raises (any exception, including :class:`KeyboardInterrupt`), the
    temporary file is deleted, ``path`` is left exactly as it was and the exception
    propagates. No partial output is ever visible at ``path``.

    Examples
    --------
    >>> with atomic_path("table.csv") as tmp:  # doctest: +SKIP
    ...     tmp.write_text("a,b\\n1,2\\n")
    """
    target = Path(path)
    _check_target(target)
    tmp = _create_temp(target)
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, target)
    except BaseException:
        with suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(target.parent)


def atomic_write_bytes(path: StrPath, data: bytes) -> None:
    """Atomically replace (or create) ``path`` with ``data``.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write. Its directory must exist.
    data : bytes
        The complete new content.

    Raises
    ------
    FileNotFoundError
        If the directory of ``path`` does not exist.
    IsADirectoryError
        If ``path`` is a directory.

    See Also
    --------
    atomic_path : The underlying context manager and its guarantees.
    """
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: StrPath, text: str, encoding: str = "utf-8") -> None:
    """Atomically replace (or create) ``path`` with ``text``.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write. Its directory must exist.
    text : str
        The complete new content. Line endings are written exactly as given (no
        platform newline translation).
    encoding : str, default "utf-8"
        Text encoding.

    Raises
    ------
    FileNotFoundError
        If the directory of ``path`` does not exist.
    IsADirectoryError
        If ``path`` is a directory.
    UnicodeEncodeError
        If ``text`` cannot be encoded (nothing is written).

    See Also
    --------
    atomic_path : The underlying context manager and its guarantees.
    """
    atomic_write_bytes(path, text.encode(encoding))


@contextmanager
def atomic_directory(path: StrPath) -> Iterator[Path]:
    """Create a directory atomically: it appears whole at ``path``, or not at all.

    Parameters
    ----------
    path : str or os.PathLike
        The directory to create. It must not exist; its parent must.

    Yields
    ------
    pathlib.Path
        ``<tmpdir>/<name of path>``, not yet existing, inside a fresh hidden sibling
        directory: create it (e.g. a writer that makes its own directory) and fill it.
        When the ``with`` block ends normally, every file in it is flushed to disk and it
        is renamed onto ``path``.

    Raises
    ------
    FileNotFoundError
        If the parent of ``path`` does not exist (nothing is written).
    FileExistsError
        If ``path`` exists, before writing or when the block ends (nothing is replaced).

    Notes
    -----
    If the block raises (any exception, including :class:`KeyboardInterrupt`), the
    temporary directory and everything in it are removed and the exception propagates.
    The directory gets the permissions of an ordinary new one (``mkdir``, umask applied).
    """
    target = Path(path)
    _check_parent(target)
    if target.exists() or target.is_symlink():
        raise FileExistsError(f"cannot write '{target}': it exists already (delete it first)")
    while True:
        tmpdir = _temp_name(target)
        try:
            tmpdir.mkdir(mode=0o700)
        except FileExistsError:  # pragma: no cover - 32 random bits collided
            continue
        break
    try:
        inner = tmpdir / target.name
        yield inner
        _fsync_tree(inner)
        if target.exists() or target.is_symlink():
            raise FileExistsError(f"cannot write '{target}': it was created while writing")
        os.rename(inner, target)
        tmpdir.rmdir()
    except BaseException:
        shutil.rmtree(tmpdir, ignore_errors=True)
        raise
    _fsync_dir(target.parent)
