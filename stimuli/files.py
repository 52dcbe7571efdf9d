"""Files on disk, handled the same way by every command: text read with or without a byte-order
mark, and new files written whole or not at all.

Reading
    :func:`open_text` and :func:`read_text` read UTF-8 text and ignore a leading byte-order mark
    (the ``utf-8-sig`` codec): Excel's "CSV UTF-8" and some editors write one, and without this a
    BOM would become part of the first column's name. Files ending in ``.gz`` are decompressed.

Writing
    :func:`write_new` (and :func:`write_text` for text) writes a file through a temporary file in
    the same folder, which becomes the file only when it is complete, so that no half-written
    file is ever seen under the real name:

    - ``replace=False`` (the default): the temporary file is hard-linked to the name, which fails
      with :class:`FileExistsError` if the name exists, so nothing is ever written over (on a file
      system without hard links the name is created exclusively and the content copied into it);
    - ``replace=True``: the temporary file is renamed over the name (``os.replace``);
    - ``fsync=True``, for raw data (session files and their sidecars): the file and its folder are
      flushed to the disk before this returns, so the file survives a crash or a power cut.

    Temporary files are named ``.partial-<pid>-<random>-<stem>~<suffix>``: the real suffix last,
    so that libraries that choose a format from it still see it, and a ``~`` before it, so that a
    search for the real files (``*_beh.csv``, the session files) never finds one. They are removed
    if writing fails; one that a killed process left behind (SIGKILL, a power cut) is removed by
    the next write of the same file on this computer, with a warning, once its process has ended
    and it is older than :data:`STALE_PARTIAL_S`.
"""

from __future__ import annotations

import glob
import gzip
import io
import logging
import os
import secrets
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

logger = logging.getLogger(__name__)

ENCODING = "utf-8-sig"
"""How text files are read: UTF-8, with a byte-order mark accepted and dropped."""


def open_text(path: Path | str) -> TextIO:
    """Open a text file for reading (``newline=""``, as the csv module wants), BOM or not;
    ``.gz`` files are decompressed."""
    path = Path(path)
    if path.suffix == ".gz":
        return io.TextIOWrapper(gzip.open(path, "rb"), encoding=ENCODING, newline="")
    return open(path, encoding=ENCODING, newline="")


def read_text(path: Path | str) -> str:
    """The whole text of a file (line ends kept as they are), BOM or not."""
    with open_text(path) as handle:
        return handle.read()


def fsync_folder(folder: Path | str) -> None:
    """Flush a folder's entries (a new or renamed file in it) to the disk, where that is possible."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # e.g. a file system or platform that cannot open folders
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


STALE_PARTIAL_S = 60.0
"""A temporary file of a process that has ended is removed once it is this old (s): a write takes
far less, and a process of the same id on another computer sharing the folder has long finished."""


def partial_name(path: Path) -> Path:
    """A fresh temporary name beside ``path`` (see the module docstring)."""
    return path.with_name(f".partial-{os.getpid()}-{secrets.token_hex(3)}-{path.stem}~"
                          f"{path.suffix}")


def _running(pid: int) -> bool:
    """Whether a process of this id runs on this computer (True where that cannot be told)."""
    if sys.platform == "win32":  # os.kill(pid, 0) would end the process there
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. another user's process
        return True
    return True


def remove_stale_partials(path: Path | str) -> list[Path]:
    """Remove the temporary files of ``path`` that killed writers left (see the module
    docstring); returns them."""
    path = Path(path)
    removed = []
    # pid, then exactly the six hex digits of partial_name: no other file's temporary matches
    pattern = (f".partial-[0-9]*-{'[0-9a-f]' * 6}-{glob.escape(path.stem)}~"
               f"{glob.escape(path.suffix)}")
    for partial in sorted(path.parent.glob(pattern)) if path.parent.is_dir() else ():
        try:
            pid = int(partial.name.split("-")[1])
            age = time.time() - partial.stat().st_mtime
        except (ValueError, OSError):
            continue
        if pid != os.getpid() and age > STALE_PARTIAL_S and not _running(pid):
            partial.unlink(missing_ok=True)
            removed.append(partial)
            logger.warning("Removed %s, left by an interrupted write of %s.", partial, path.name)
    return removed


def write_new(path: Path | str, write: Callable[[Path], object], *, replace: bool = False,
              fsync: bool = False) -> Path:
    """Write a file whole or not at all (see the module docstring).

    Parameters
    ----------
    path : path-like
        The file to make; its folder must exist.
    write : callable
        Called with a temporary path in the same folder; writes the whole content there.
    replace : bool
        Replace an existing file (by rename). Without it an existing file is never touched.
    fsync : bool
        Flush the file and its folder to the disk (raw data).

    Returns
    -------
    Path

    Raises
    ------
    FileExistsError
        If ``path`` exists and ``replace`` is false; the message names the file.
    """
    path = Path(path)
    if not replace and path.exists():  # early, so that no work is done for nothing
        raise FileExistsError(f"{path} already exists; it is never overwritten.")
    remove_stale_partials(path)
    partial = partial_name(path)
    try:
        write(partial)
        if fsync:
            with open(partial, "rb+") as handle:
                os.fsync(handle.fileno())
        if replace:
            os.replace(partial, path)
        else:
            _link(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    if fsync:
        fsync_folder(path.parent)
    return path


def _link(partial: Path, path: Path) -> None:
    """Give ``partial``'s content the name ``path``, refusing an existing name."""
    try:
        os.link(partial, path)  # atomic, and refuses an existing name
    except FileExistsError:
        raise FileExistsError(f"{path} already exists; it is never overwritten.") from None
    except OSError:  # a file system without hard links (e.g. FAT): create the name exclusively
        with open(partial, "rb") as source, open(path, "xb") as target:
            shutil.copyfileobj(source, target)
            target.flush()
            os.fsync(target.fileno())


def write_text(path: Path | str, text: str, *, replace: bool = False, fsync: bool = False) -> Path:
    """Write UTF-8 text (line ends as given) whole or not at all; see :func:`write_new`."""
    def write(partial: Path) -> None:
        with open(partial, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)
    return write_new(path, write, replace=replace, fsync=fsync)
