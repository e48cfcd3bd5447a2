"""Result files and output directories.

Files are written atomically (a temporary sibling, then a rename): a reader, or an
interrupted run, never sees half a file, and a failed write leaves no temporary behind.

An output directory is built by :class:`OutputDirectory` in a hidden sibling and renamed
into place when the run ends, so a run that fails leaves neither an empty nor a partial
directory, and the previous result stays whole until the new one is complete.  Every
directory it makes holds a marker file :data:`MARKER` (the command, the times, the files
written); only a marked directory whose every file is listed in its marker is ever
replaced, and only when asked (``force``).  Nothing this package did not write is deleted.

A run interrupted (Ctrl-C, SIGTERM) keeps what it finished, marked ``"complete": false``; it
never takes the place of a complete earlier result: that stays, and the partial result is put
beside it as ``DIR.interrupted-<UTC time>``.  A hidden sibling left by a run that was killed
outright (its marker names the host and the process, which is gone) is removed by the next run
into the same directory.
"""

from __future__ import annotations

import datetime
import glob
import io
import json
import math
import os
import shutil
import socket
import tempfile
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from fokker_planck.errors import InvalidParameterError
from fokker_planck.schema import OUTPUT_MARKER as MARKER

__all__ = ["atomic_write_bytes", "write_json", "write_npz", "jsonable", "MARKER", "OutputDirectory", "record_files",
           "foreign_files", "mark_complete", "remove_stale_siblings"]

#: the file that marks a directory as written by fokker-planck (JSON: command, times, files)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary sibling, removed again if anything fails."""
    path = Path(path)
    tmp = path.with_name("." + path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def jsonable(x):
    """x with numpy scalars/arrays made plain, non-finite floats as null, complex as {re, im}."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (complex, np.complexfloating)):
        return {"re": jsonable(x.real), "im": jsonable(x.imag)}
    return x


def write_json(path: Path, obj: dict) -> None:
    """Write ``obj`` as indented JSON (numpy values converted by :func:`jsonable`, NaN refused) atomically to ``path``."""
    atomic_write_bytes(path, (json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n").encode())


def write_npz(path: Path, **arrays) -> None:
    """Write the named ``arrays`` as an uncompressed .npz file atomically to ``path`` (a reader never sees half of it)."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


# -- output directories ---------------------------------------------------------------
def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _files_under(d: Path) -> list[str]:
    """Every entry under d (files, and directories as 'name/'), relative, the marker apart."""
    out = []
    for root, dirs, files in os.walk(d):
        rel = Path(root).relative_to(d)
        out += [f"{(rel / n).as_posix()}/" for n in dirs]
        out += [(rel / n).as_posix() for n in files if not (root == str(d) and n == MARKER)]
    return sorted(out)


def _read_marker(d: Path) -> dict | None:
    try:
        marker = json.loads((d / MARKER).read_text())
    except (OSError, ValueError):
        return None
    return marker if isinstance(marker, dict) and marker.get("tool") == "fokker-planck" else None


def _write_marker(d: Path, command: Sequence[str], started: str, *, complete: bool) -> None:
    write_json(d / MARKER, {"tool": "fokker-planck", "command": list(command), "started": started, "finished": _now(),
                            "complete": complete, "host": socket.gethostname(), "pid": os.getpid(),
                            "files": _files_under(d)})


def _gone(marker: dict) -> bool:
    """Whether the process that wrote ``marker`` ran on this host and has ended (False when unsure)."""
    pid = marker.get("pid")
    if marker.get("host") != socket.gethostname() or type(pid) is not int or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # alive, another user's
        return False
    return pid == os.getpid()  # (a marker of this very process is no leftover)


def remove_stale_siblings(target: Path) -> list[Path]:
    """Remove the hidden siblings ``.NAME.fokker-planck-new-*`` of ``target`` that a run of this
    tool on this host left when it was killed (its marker's process is gone); returns them.
    A sibling without such a marker, or of a run still alive or on another host, stays."""
    target = Path(os.path.abspath(target))
    removed = []
    try:
        siblings = list(target.parent.glob(f".{glob.escape(target.name)}.fokker-planck-new-*"))
    except OSError:
        return removed
    for p in siblings:
        if p.is_symlink() or not p.is_dir():
            continue
        marker = _read_marker(p)
        if marker is not None and marker.get("complete") is False and _gone(marker):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def record_files(d: Path, files: Iterable[Path]) -> None:
    """Add the files a command wrote into an existing marked directory (e.g. ``plot``'s figures)
    to its marker, and only those: a file the user put there stays foreign (never replaced)."""
    d = Path(d)
    marker = _read_marker(d)
    if marker is not None:
        rel = [Path(f).resolve().relative_to(d.resolve()).as_posix() for f in files]
        marker["files"] = sorted(set(marker.get("files", [])) | set(rel))
        write_json(d / MARKER, marker)


def mark_complete(d: Path, complete: bool) -> None:
    """Set ``"complete"`` in the marker of ``d``, a directory this tool wrote and fills in place (sweep)."""
    marker = _read_marker(Path(d))
    if marker is not None and marker.get("complete") is not complete:
        marker.update(complete=complete, finished=_now())
        write_json(Path(d) / MARKER, marker)


def foreign_files(d: Path, files: Iterable[Path]) -> list[Path]:
    """Those of ``files`` (paths in ``d``) that exist but that this tool did not write into ``d``."""
    d = Path(d)
    marker = _read_marker(d)
    ours = set(marker.get("files", [])) if marker is not None else set()
    return [Path(f) for f in files if Path(f).exists() and Path(f).resolve().relative_to(d.resolve()).as_posix() not in ours]


class OutputDirectory:
    """The output directory of one run, built aside and put in place at the end.

    ``OutputDirectory(target, force=..., command=argv, inputs=[case files], label="--out")``
    checks the target at once (nothing is touched); ``with out as d:`` creates the hidden
    sibling ``d`` to write into.  On success (or Ctrl-C, keeping what was finished) ``d``
    is renamed to ``target``; on any other error ``d`` and the parent directories this run
    created are removed and ``target`` is left as it was.  A run that stops early without an
    exception (a sampler that keeps its finished streams) says so with :meth:`interrupted`.
    An interrupted run is marked ``"complete": false`` and never replaces a complete result:
    it is put beside it instead (:attr:`aside`, said in :attr:`note`).

    A target may be a new path, an empty directory, or, with ``force``, a directory this
    tool wrote (marked, every entry listed in its marker, holding none of ``inputs``).
    Anything else is refused with :class:`~fokker_planck.errors.InvalidParameterError`.
    """

    def __init__(self, target: str | Path, *, force: bool, command: Sequence[str] = (), inputs: Iterable[str | Path] = (), label: str = "output") -> None:
        if str(target).strip() == "":
            raise InvalidParameterError(f"{label} {str(target)!r}: expected the path of a directory to create")
        self.target = Path(target)
        self._abs = Path(os.path.abspath(target))
        self.force = bool(force)
        self.command = list(command)
        self.inputs = [Path(p) for p in inputs]
        self.label = label
        self.path: Path | None = None
        self._created: list[Path] = []
        self._interrupted = False
        #: where an interrupted run's partial result went when a complete one was kept (else None)
        self.aside: Path | None = None
        #: one clause for the user about :attr:`aside` ("" when there is nothing to say)
        self.note = ""
        self.check()

    def interrupted(self) -> None:
        """The run was interrupted but ends normally (what it finished is written): the result is
        marked incomplete and does not replace a complete one (class docstring)."""
        self._interrupted = True

    def _refuse(self, why: str) -> None:
        raise InvalidParameterError(f"{self.label} {str(self.target)!r}: {why}")

    def check(self) -> None:
        """Refuse a target this run may not write (read-only: nothing is created or removed)."""
        t = self._abs
        for parent in t.parents:
            if parent.exists() or parent.is_symlink():
                if not parent.is_dir():
                    self._refuse(f"{str(parent)!r} is a file, not a directory")
                break
        if t.is_symlink():
            self._refuse("is a symbolic link; give the directory itself")
        if not t.exists():
            return
        if not t.is_dir():
            self._refuse("is a file, not a directory; it is not replaced, even with --force")
        entries = list(t.iterdir())
        if not entries:
            return
        marker = _read_marker(t)
        if marker is None:
            self._refuse(f"exists and was not written by fokker-planck (no {MARKER} marker); it is not replaced, even with --force: choose a new directory")
        if not self.force:
            self._refuse("holds an earlier result; pass --force to replace it")
        real = t.resolve()
        for p in self.inputs:
            if real == p.resolve() or real in p.resolve().parents:
                self._refuse(f"holds the input {str(p)!r}; it is not replaced")
        foreign = sorted(set(_files_under(t)) - set(marker.get("files", [])))
        if foreign:
            self._refuse(f"holds {foreign[0]!r}, which fokker-planck did not write; it is not replaced, even with --force")

    def __enter__(self) -> Path:
        self.started = _now()
        parent = self._abs.parent
        missing = [p for p in [parent, *parent.parents] if not p.exists()]
        for p in reversed(missing):
            p.mkdir()
            self._created.append(p)
        remove_stale_siblings(self._abs)
        try:
            # a fresh name (mkdtemp never reuses an existing path), so nothing of anyone else's is ever discarded
            self.path = Path(tempfile.mkdtemp(prefix=f".{self._abs.name}.fokker-planck-new-", dir=parent))
            os.chmod(self.path, 0o777 & ~_umask())  # mkdtemp makes it private; the output is an ordinary directory
            _write_marker(self.path, self.command, self.started, complete=False)
        except BaseException:
            self._discard()
            raise
        return self.path

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None or (issubclass(exc_type, KeyboardInterrupt) and _files_under(self.path)):
            try:
                self._commit(complete=exc_type is None and not self._interrupted)
            except BaseException:
                self._discard()
                raise
            if exc is not None and self.note:
                exc.add_note(self.note)  # for the command line's one line
        else:
            self._discard()
        return False

    def _put_aside(self) -> None:
        """Rename the partial result to a new visible sibling of the target, named for the time."""
        t = self._abs
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        for n in range(1, 1000):
            aside = t.with_name(f"{t.name}.interrupted-{stamp}" + ("" if n == 1 else f"-{n}"))
            try:
                os.mkdir(aside)  # the name is ours now (mkdir fails on any existing path, a symlink too)
            except FileExistsError:
                continue
            break
        os.rename(self.path, aside)  # onto the empty directory just made
        self.path = self.aside = self.target.parent / aside.name if self.target.name else aside  # as the user named it
        self.note = (f"the earlier complete result in {str(self.target)!r} is kept; this run's partial result "
                     f"is in {str(self.aside)!r}")

    def _commit(self, *, complete: bool) -> None:
        _write_marker(self.path, self.command, self.started, complete=complete)
        t = self._abs
        if not complete and t.is_dir() and (_read_marker(t) or {}).get("complete") is True:
            self._put_aside()
            return
        if t.is_dir() and any(t.iterdir()):
            self.check()  # the target may have changed during the run
            old = Path(tempfile.mkdtemp(prefix=f".{t.name}.fokker-planck-old-", dir=t.parent))
            os.rename(t, old)  # onto the empty directory just made
            try:
                os.rename(self.path, t)
            except BaseException:
                os.rename(old, t)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(self.path, t)  # a new path, or an empty directory
        self.path = self.target

    def _discard(self) -> None:
        if self.path is not None and self.path != self.target:
            shutil.rmtree(self.path, ignore_errors=True)
        for p in reversed(self._created):
            try:
                p.rmdir()
            except OSError:
                pass
        self._created = []
