"""Where a command may write, and writing an output folder whole.

Every command that writes checks its output first, with the same rules and messages:

- :func:`check_output_file` for a file (``render``, ``viewer``, ``predict``, ``schedule``): not a
  folder, not an input file and not inside an input folder, and an existing file is replaced only
  with ``--overwrite`` and only if it is what this command writes (``recognise``);
- :func:`check_output_folder` for a folder (``fit``, ``analysis run``, the walker-set writers): not
  an input, not inside one and not holding one; new or empty, or, with ``--overwrite``, an earlier
  output of the same command and nothing else: the folder holds that command's manifest (e.g.
  ``analysis-run.json``, :class:`Manifest`), nothing the manifest does not list, and no session data
  file (``*_beh.csv``).

:func:`write_folder` writes a folder all or nothing. The files go into a hidden sibling folder,
``.OUT.partial-<pid>-<random>``, which becomes OUT only when it is complete (one rename); an earlier
output that ``--overwrite`` replaces is moved aside (``.OUT.old-<pid>-<random>``) and only the files
its manifest lists are deleted from it. While it writes, the process holds an OS lock on
``.OUT.run-<pid>-<random>.lock`` beside them. A run that was killed (SIGKILL, a power cut) leaves
these hidden siblings behind; the next :func:`write_folder` for the same OUT finds them (their lock
is free: nobody is writing) and removes them, or, if OUT itself is missing because the kill came
between the two renames, puts the earlier output back. Hidden siblings without a lock file (made by
older versions) or on a platform without file locks are never removed, only named in a warning.
"""

from __future__ import annotations

import json
import logging
import os
import secrets
import shutil
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from .files import write_text

try:
    import fcntl
except ImportError:  # Windows: stale folders are named, never removed
    fcntl = None

logger = logging.getLogger(__name__)

DATA_FILE_SUFFIX = "_beh.csv"
"""Session data files, which no output ever replaces (``experiment.formats.session``)."""


# ----------------------------------------------------------------------------------------------
# Checks

def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def _nearest_existing(path: Path) -> Path:
    return next(p for p in (path, *path.parents) if p.exists())


def check_not_an_input(path: Path | str, inputs: Iterable[Path | str | None], *,
                       flag: str = "--out", folder: bool = False) -> Path:
    """Refuse an output that is an input, lies inside an input folder, or (for an output
    ``folder``) holds an input; returns the resolved path.

    Raises
    ------
    ValueError
        Naming the flag, the output and the input.
    """
    out = Path(path).resolve()
    for given in inputs:
        if given is None:
            continue
        source = Path(given).resolve()
        if out == source:
            raise ValueError(f"{flag} {path} is the input {given}; write the output beside the "
                             "data, under a name of its own.")
        if source.is_dir() and _inside(out, source):
            raise ValueError(f"{flag} {path} lies inside the input folder {given}; write the output "
                             "outside the data it is made from.")
        if folder and _inside(source, out):
            raise ValueError(f"{flag} {path} holds the input {given}; write the output to a "
                             "folder of its own.")
    return out


def check_output_file(path: Path | str, *, inputs: Iterable[Path | str | None] = (),
                      overwrite: bool = False, recognise: Callable[[Path], bool] | None = None,
                      what: str = "this command", kind: str = "it", flag: str = "--out",
                      make_folder: bool = True) -> Path:
    """Check a file a command is about to write (see the module docstring).

    Parameters
    ----------
    path : path-like
    inputs : paths
        The command's input files and folders (None entries are skipped).
    overwrite : bool
        ``--overwrite`` was given.
    recognise : callable, optional
        Whether an existing file is one this command writes (e.g. a PNG for ``render``); without
        it an existing file is never replaced.
    what : str
        The command, for messages (``'python -m stimuli render'``).
    kind : str
        What the file is, for the message that refuses an existing one (``a schedule``).
    flag : str
        The option that named the file.
    make_folder : bool
        The file's folder may be made; otherwise it must exist.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        The path is a folder, an input or inside one, or its folder cannot be made.
    FileExistsError
        The file exists and may not be replaced.
    """
    out = Path(path)
    if out.is_dir():
        raise ValueError(f"{flag} {path} is a folder; give the name of a new file in it.")
    check_not_an_input(out, inputs, flag=flag)
    folder = out.absolute().parent
    existing = _nearest_existing(folder)
    if not existing.is_dir():
        raise ValueError(f"{flag} {path}: {existing} is a file, not a folder.")
    if existing != folder and not make_folder:
        raise ValueError(f"{flag} {path}: the folder {folder} does not exist; make it first "
                         f"(mkdir -p {folder}).")
    if out.exists():
        if recognise is None:
            raise FileExistsError(f"{path} already exists; {kind} is never overwritten. Choose "
                                  f"another {flag} file.")
        if not overwrite:
            raise FileExistsError(f"{flag} {path} exists; choose a new file name (or pass "
                                  "--overwrite).")
        if not recognise(out):
            raise FileExistsError(f"--overwrite refused: {path} was not written by {what} (it is "
                                  "not a file of the kind it writes), so it is not replaced. Choose "
                                  "a new file name.")
    return out


PICTURE_SIGNATURES: dict[str, tuple[int, bytes]] = {
    ".png": (0, b"\x89PNG\r\n\x1a\n"), ".gif": (0, b"GIF8"), ".mp4": (4, b"ftyp"),
    ".pdf": (0, b"%PDF-")}
"""How each picture format a command writes begins: (offset, bytes). An SVG document is
recognised by ``<svg`` in its first KiB instead (an XML prolog or comments may come first)."""


def is_picture(path: Path | str, suffix: str) -> bool:
    """Whether ``path`` holds a picture of the format of ``suffix`` (``.png``, ``.gif``, ``.mp4``,
    ``.pdf``, ``.svg``): what ``render --overwrite`` may replace."""
    suffix = suffix.lower()
    offset, signature = PICTURE_SIGNATURES.get(suffix, (0, None))
    if signature is None and suffix != ".svg":
        return False
    try:
        with open(path, "rb") as handle:
            head = handle.read(1024 if signature is None else offset + len(signature))
    except OSError:
        return False
    return b"<svg" in head if signature is None else head[offset:] == signature


@dataclass(frozen=True)
class Manifest:
    """The list of files a command wrote into its output folder, which lets ``--overwrite`` replace
    that output and nothing else.

    The file ``name`` holds ``{"format": format, "version": 1, **details, "files": [...]}`` (the
    files relative to the folder, POSIX, sorted, without the manifest itself).
    """

    name: str
    format: str
    command: str
    """The command, for messages: ``'python -m analysis run'``."""
    label: str
    """What the output is called in messages: ``analysis``."""
    details: Mapping[str, Any] = field(default_factory=dict)

    def write(self, folder: Path) -> Path:
        """Write the manifest of everything now in ``folder``."""
        files, _, _ = contents(folder)
        document = {"format": self.format, "version": 1, **self.details, "files": files}
        return write_text(folder / self.name, json.dumps(document, indent=1) + "\n")


def contents(folder: Path) -> tuple[list[str], list[str], list[str]]:
    """Relative paths (POSIX) of the regular files, the folders and everything else (symbolic
    links, devices, …) under ``folder``, without following links."""
    files, folders, other = [], [], []
    for root, dirs, names in os.walk(folder, followlinks=False):
        base = Path(root)
        for name in dirs + names:
            path = base / name
            relative = path.relative_to(folder).as_posix()
            if path.is_symlink() or not (path.is_file() or path.is_dir()):
                other.append(relative)
            elif path.is_dir():
                folders.append(relative)
            else:
                files.append(relative)
    return sorted(files), sorted(folders), sorted(other)


def listing(entries: Sequence[str], limit: int = 6) -> str:
    """``a, b, c and 4 more``."""
    shown = ", ".join(entries[:limit])
    return shown + (f" and {len(entries) - limit} more" if len(entries) > limit else "")


def _top_level(folder: Path) -> str:
    """What a folder holds, at its top level: ``sub-09/ (1 file), labbook.txt``."""
    items = []
    for path in sorted(folder.iterdir()):
        if path.is_dir() and not path.is_symlink():
            n = sum(len(names) for _, _, names in os.walk(path))
            items.append(f"{path.name}/ ({n} file{'s' if n != 1 else ''})")
        else:
            items.append(path.name)
    return listing(items)


def check_previous_output(folder: Path | str, manifest: Manifest,
                          shown: Path | str | None = None, flag: str = "--out") -> list[str]:
    """Check that ``folder`` is an earlier output of ``manifest.command`` and nothing more.

    Returns
    -------
    list of str
        The files its manifest lists (relative POSIX paths) and the manifest, which replacing it
        deletes.

    Raises
    ------
    FileExistsError
        If it holds a session data file, has no readable manifest, or holds anything the manifest
        does not list; the message names the folder and what is in it.
    """
    folder = Path(folder)
    shown = folder if shown is None else shown
    files, folders, other = contents(folder)
    refused = f"--overwrite refused: {flag} {shown}"
    data = [f for f in files + other if f.endswith(DATA_FILE_SUFFIX)]
    if data:
        raise FileExistsError(f"{refused} holds session data files ({listing(data)}); an output "
                              "never replaces a folder with data. Choose a new output folder.")
    path = folder / manifest.name
    if manifest.name not in files:
        raise FileExistsError(f"{refused} was not written by '{manifest.command}' (it has no "
                              f"{manifest.name}), so it is not replaced. It holds: "
                              f"{_top_level(folder)}. Choose a new output folder.")
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
        listed = document["files"] if document.get("format") == manifest.format else None
        if not (isinstance(listed, list) and all(isinstance(f, str) for f in listed)):
            raise ValueError(f"not an {manifest.format!r} document with a list of files")
    except (OSError, UnicodeDecodeError, ValueError, KeyError, AttributeError) as err:
        raise FileExistsError(f"{refused}: its {manifest.name} cannot be read ({err}), so it is not "
                              f"replaced. It holds: {_top_level(folder)}. Choose a new output "
                              "folder.") from None
    safe = {f for f in listed if not PurePosixPath(f).is_absolute() and ".." not in
            PurePosixPath(f).parts}
    parents = {p.as_posix() for f in safe for p in PurePosixPath(f).parents if p.parts}
    unlisted = ([f for f in files if f not in safe and f != manifest.name]
                + [f"{d}/" for d in folders if d not in parents]
                + [f"{o} (not a regular file)" for o in other])
    if unlisted:
        raise FileExistsError(f"{refused} holds what the earlier {manifest.label} did not write (not "
                              f"in its {manifest.name}): {listing(unlisted)}. Move that out of the "
                              "folder, or choose a new output folder.")
    return [*sorted(f for f in safe if f in files), manifest.name]


def check_output_folder(path: Path | str, *, inputs: Iterable[Path | str | None] = (),
                        overwrite: bool = False, manifest: Manifest | None = None,
                        what: str = "the output", flag: str = "--out") -> Path:
    """Check a folder a command is about to write (see the module docstring).

    Parameters
    ----------
    path : path-like
    inputs : paths
        The command's inputs (None entries are skipped).
    overwrite : bool
        ``--overwrite`` was given; it needs ``manifest``.
    manifest : Manifest, optional
        The manifest the command writes (without one, a folder is never replaced).
    what : str
        What is written, for messages (``a walker set``).
    flag : str

    Returns
    -------
    Path
        The resolved folder.

    Raises
    ------
    ValueError
        The folder overlaps an input, is a file, or cannot be made or written.
    FileExistsError
        It is not empty and may not be replaced (:func:`check_previous_output`).
    """
    out = check_not_an_input(path, inputs, flag=flag, folder=True)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{flag} {path} is a file, not a folder.")
    existing = _nearest_existing(out)
    if not existing.is_dir():
        raise ValueError(f"{flag} {path} cannot be made: {existing} is a file, not a folder.")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {path} cannot be written: {existing} is not writable.")
    if out.is_dir() and any(out.iterdir()):
        if manifest is None:
            raise FileExistsError(f"{path} is not empty; {what} is written into a new or empty "
                                  "folder so that no data file is ever overwritten.")
        if not overwrite:
            raise FileExistsError(f"{path} is not empty; choose a new output folder (or pass "
                                  f"--overwrite to replace the output of an earlier "
                                  f"'{manifest.command}' there).")
        check_previous_output(out, manifest, path, flag)
    return out


# ----------------------------------------------------------------------------------------------
# Writing a folder whole

class _RunLock:
    """The lock a :func:`write_folder` holds on ``.OUT.run-<token>.lock`` while it writes."""

    def __init__(self, out: Path):
        self.token = f"{os.getpid()}-{secrets.token_hex(3)}"
        self.path = out.parent / f".{out.name}.run-{self.token}.lock"
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        if fcntl is not None:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)

    def release(self) -> None:
        self.path.unlink(missing_ok=True)
        os.close(self.fd)


def _is_free(lock: Path) -> bool | None:
    """Whether nobody holds ``lock`` (True), somebody does (False), or it cannot be told (None)."""
    if fcntl is None:
        return None
    try:
        fd = os.open(lock, os.O_RDWR)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    finally:
        os.close(fd)  # closing releases a lock just taken
    return True


def leftovers(out: Path | str) -> list[Path]:
    """The hidden siblings that writing ``out`` uses (``.OUT.partial-*``, ``.OUT.old-*``,
    ``.OUT.run-*.lock``), whoever made them."""
    out = Path(out)
    if not out.parent.is_dir():
        return []
    return sorted(p for kind in ("partial", "old", "run") for p in
                  out.parent.glob(f".{out.name}.{kind}-*"))


def clean_stale(out: Path | str) -> list[str]:
    """Remove what killed runs writing ``out`` left behind (see the module docstring).

    Returns
    -------
    list of str
        What was done, one line each (also logged as warnings); leftovers that cannot be
        told to be stale are named, not removed.
    """
    out = Path(out)
    done = []
    handled: set[Path] = set()
    for lock in out.parent.glob(f".{out.name}.run-*.lock") if out.parent.is_dir() else ():
        token = lock.name[len(f".{out.name}.run-"):-len(".lock")]
        partial = out.parent / f".{out.name}.partial-{token}"
        old = out.parent / f".{out.name}.old-{token}"
        handled |= {lock, partial, old}
        if _is_free(lock) is not True:
            continue  # being written now, or cannot be told
        if old.is_dir() and not out.exists():
            os.replace(old, out)
            done.append(f"{out}: put back the earlier output that an interrupted run had moved "
                        f"aside to {old.name}")
        elif old.is_dir():
            done.append(f"{old}: the earlier output of {out} that an interrupted run had moved "
                        "aside is kept; look through it and delete it")
        if partial.is_dir():
            shutil.rmtree(partial, ignore_errors=True)
            done.append(f"{partial}: removed the incomplete output of an interrupted run")
        lock.unlink(missing_ok=True)
    unknown = [p for p in leftovers(out) if p not in handled]
    if unknown:
        done.append(f"{listing([str(p) for p in unknown])}: left by an interrupted write of {out} "
                    "(by an older version, or on a system without file locks); delete "
                    f"{'it' if len(unknown) == 1 else 'them'} if no such write is running")
    for line in done:
        logger.warning("%s.", line)
    return done


def write_folder(out: Path | str, write: Callable[[Path], object], *,
                 manifest: Manifest | None = None, overwrite: bool = False,
                 what: str = "the output", shown: Path | str | None = None) -> Path:
    """Write a folder all or nothing (see the module docstring).

    Parameters
    ----------
    out : path-like
        The folder: new, empty, or (with ``overwrite`` and a ``manifest``) an earlier output of the
        same command, which is replaced.
    write : callable
        Called with the hidden folder to write into.
    manifest : Manifest, optional
        Written last, listing every file.
    overwrite : bool
    what : str
        What is written, for messages.
    shown : path-like, optional
        The folder's name in messages (default ``out``).

    Returns
    -------
    Path

    Raises
    ------
    FileExistsError
        ``out`` is not empty and may not be replaced, also when it filled while this ran.
    """
    out = Path(out)
    shown = out if shown is None else shown
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(out)
    run = _RunLock(out)
    partial = out.parent / f".{out.name}.partial-{run.token}"
    try:
        partial.mkdir()
        write(partial)
        if manifest is not None:
            manifest.write(partial)
        _replace(partial, out, run.token, manifest if overwrite else None, what, shown)
    finally:
        shutil.rmtree(partial, ignore_errors=True)
        run.release()
    return out


def _replace(partial: Path, out: Path, token: str, manifest: Manifest | None, what: str,
             shown: Path | str) -> None:
    """Move the finished folder into place; an earlier output is replaced only at the very end,
    after checking it once more, and only the files its manifest lists are deleted."""
    if not (out.is_dir() and any(out.iterdir())):
        try:
            os.replace(partial, out)  # rename(2): onto a new name or an empty folder only
        except OSError as err:
            raise FileExistsError(f"{shown} changed while {what} was written ({err.strerror}); "
                                  "nothing was written there. Run again.") from None
        return
    if manifest is None:
        raise FileExistsError(f"{shown} is not empty; {what} is written into a new or empty folder "
                              "so that no data file is ever overwritten.")
    old = out.parent / f".{out.name}.old-{token}"
    changed = (f"{shown} changed while {what} was written (another run wrote there at the same "
               "time); nothing of this run was written there")
    try:
        os.replace(out, old)
    except OSError as err:  # another run moved it aside first
        raise FileExistsError(f"{changed} ({err.strerror}). Run again.") from None
    try:
        listed = check_previous_output(old, manifest, shown)
        os.replace(partial, out)
    except BaseException as err:
        try:
            os.replace(old, out)
        except OSError:  # another run put its output in place meanwhile: keep this one's old
            raise FileExistsError(f"{changed}, and the output it was to replace is kept in "
                                  f"{old}; look through it and delete it.") from None
        if isinstance(err, OSError) and not isinstance(err, FileExistsError):
            raise FileExistsError(f"{changed} ({err.strerror}). Run again.") from None
        raise
    _remove_listed(old, listed)


def _remove_listed(old: Path, listed: list[str]) -> None:
    """Delete the listed files of an earlier output and the folders they leave empty; keep (and
    name) the folder if anything else is left in it."""
    for name in listed:
        (old / name).unlink(missing_ok=True)
    for root, _, _ in sorted(os.walk(old), key=lambda entry: -len(Path(entry[0]).parts)):
        try:
            Path(root).rmdir()
        except OSError:
            pass
    if old.exists():
        logger.warning("The earlier output was replaced, but %s keeps files that appeared in it "
                       "during the run: %s", old, listing(contents(old)[0]))
