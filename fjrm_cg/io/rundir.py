"""All-or-nothing output folders (docs/reliability.md "Faults tried").

A command writes into a temporary sibling of its ``--out`` folder; when the run is complete
(or has failed and written its failure record) the sibling gets a ``run.json`` manifest,
written last, and takes the place of ``--out`` in one step.  So ``--out`` holds either one
whole run or the previous whole run, and a killed run leaves only its sibling, which the
next run into the same folder removes.  A lock beside ``--out`` is held from :meth:`RunFolder.open`
to :meth:`RunFolder.commit`, and the commit checks the old folder again under it: a file a user
put there during the run makes the commit refuse, and the new run is kept beside the old one as
``NAME.new-<YYYYmmdd-HHMMSS>`` (nothing deleted).  The replaced folder's mode (and its owner,
when running as root) carry over to the new one.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import hashlib
import json
import logging
import os
import shutil
import stat
import sys
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Sequence


from ..errors import OutputError
from .outputs import write_json_atomic

__all__ = ["OutputError", "RunFolder", "RUN_MANIFEST", "file_hashes"]

#: The manifest of a run, written last.
RUN_MANIFEST = "run.json"

_STAGING = ".{name}.partial-{pid}"
#: The lock beside ``--out``, held from open to commit (one writer at a time; the kernel
#: releases it when the process dies, so a killed run leaves no stale lock).
_LOCK = ".{name}.lock"
_OLD = ".{name}.old-{pid}"
#: A new run kept beside ``--out`` when the commit finds files a user added during the run
#: (visible, so the user sees it; the timestamp is the commit's, local time).
_KEPT = "{name}.new-{stamp}"
#: renameat2(2) flag that swaps two paths atomically (Linux >= 3.15).
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100




def file_hashes(folder: Path) -> dict[str, str]:
    """SHA-256 of every file below ``folder`` (relative POSIX paths), the manifest excluded."""
    out = {}
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        rel = path.relative_to(folder).as_posix()
        if rel != RUN_MANIFEST:
            out[rel] = _digest(path)
    return out


def _digest(path: Path) -> str:
    """SHA-256 of a file, read in chunks (a long run's trajectory need not fit in memory)."""
    with path.open("rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths atomically; False where the system cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    return fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0


def _foreign_contents(out: Path) -> str | None:
    """What in ``out`` a replacement would delete that no fjrm-cg run wrote (None: nothing): a
    folder of other files, or a previous run's folder with anything that run did not write as it
    wrote it (a user's notes or folders, a module generated into it, an edited report)."""
    if not out.is_dir() or not any(out.iterdir()):
        return None
    if not (out / RUN_MANIFEST).is_file():
        return (f"holds files that are not an fjrm-cg run (no {RUN_MANIFEST}); a run replaces its --out folder "
                "whole, so name an empty or new folder, or a previous run's")
    try:
        listed = json.loads((out / RUN_MANIFEST).read_text()).get("files")
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        listed = None
    if not isinstance(listed, dict):
        return (f"its {RUN_MANIFEST} is damaged (no file list), so the files a run would delete cannot be told "
                "from yours; name an empty or new folder")
    folders = {parent.as_posix() for name in listed for parent in Path(name).parents}
    foreign, edited = [], []
    for p in sorted(out.rglob("*")):
        rel = p.relative_to(out).as_posix()
        if rel == RUN_MANIFEST:
            continue
        if p.is_dir() and not p.is_symlink():
            if rel not in folders:
                foreign.append(rel + "/")
        elif rel not in listed:
            foreign.append(rel)
        elif not p.is_file() or _digest(p) != listed[rel]:
            edited.append(rel)
    for what, names in (("files the previous run did not write", foreign), ("files edited since the run",
                                                                           edited)):
        if names:
            shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
            return f"holds {what} ({shown}); a run replaces its --out folder whole, so move them or name another folder"
    return None


def _carry_mode_and_owner(old: Path, new: Path) -> None:
    """The replaced folder's permission bits (sticky and setgid too), and, when running as root,
    its owner and group, onto the new one: a replacement keeps who may write the folder."""
    st = old.stat()
    if os.geteuid() == 0:
        os.chown(new, st.st_uid, st.st_gid)
    os.chmod(new, stat.S_IMODE(st.st_mode))


@dataclass
class RunFolder:
    """The staging folder of one run into ``out``.

    Use :meth:`open` before computing (it fails with :class:`OutputError` at once when ``out``
    cannot hold a run), write every file into :attr:`path`, then :meth:`commit` (or
    :meth:`discard`, which keeps the previous run).
    """

    out: Path
    command: str
    argv: Sequence[str]
    scenario_text: str | None = None
    path: Path | None = field(init=False, default=None)
    started: float = field(init=False, default=0.0)
    _lock: int | None = field(init=False, default=None, repr=False)

    def open(self) -> Path:
        out = Path(self.out)
        try:
            resolved, here = out.resolve(strict=False), Path.cwd().resolve()
        except (RuntimeError, OSError) as exc:      # RuntimeError: a symlink loop (Python < 3.13)
            why = "a symlink loop" if isinstance(exc, RuntimeError) or exc.errno == errno.ELOOP else exc.strerror
            raise OutputError(f"--out {out}: cannot be resolved ({why}); name a folder") from None
        if out.exists() and not out.is_dir():
            raise OutputError(f"--out {out}: is a file, expected a folder (or a path that does not exist)")
        if resolved == here or resolved in here.parents:
            raise OutputError(f"--out {out}: is the working folder or above it; a run replaces its --out folder "
                              "whole, so name a folder of its own")
        parent = resolved.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"--out {out}: cannot create its parent folder {parent} ({exc.strerror})") from None
        self._acquire(parent / _LOCK.format(name=resolved.name), out)
        try:
            self._check_contents(out)
        except BaseException:
            self._release()
            raise
        self._remove_leftovers(parent, resolved.name)
        self.path = parent / _STAGING.format(name=resolved.name, pid=os.getpid())
        try:
            self.path.mkdir()
        except OSError as exc:
            self._release()
            raise OutputError(f"--out {out}: cannot write in {parent} ({exc.strerror})") from None
        self.started = time.time()
        return self.path

    def _acquire(self, lock: Path, out: Path) -> None:
        """Take the folder's lock, or refuse at once when another command holds it."""
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputError(f"--out {out}: cannot write in {lock.parent} ({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 32).decode("ascii", "replace").strip()
            os.close(fd)
            raise OutputError(f"--out {out}: another fjrm-cg command{' (pid ' + holder + ')' if holder else ''} is "
                              "writing this folder; wait for it to end or name another folder") from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._lock = fd

    def _release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)        # closing the descriptor releases the flock
            self._lock = None

    def _check_contents(self, out: Path) -> None:
        """``out`` is empty, new, or a previous run holding only what that run wrote."""
        problem = _foreign_contents(out)
        if problem is not None:
            raise OutputError(f"--out {out}: {problem}")

    @staticmethod
    def _remove_leftovers(parent: Path, name: str) -> None:
        """Staging and old folders of earlier runs into the same ``--out`` whose process is gone.
        Names are compared as plain strings (``name`` may hold ``*`` or ``[``: never a glob)."""
        prefixes = [pattern.format(name=name, pid="") for pattern in (_STAGING, _OLD)]
        with os.scandir(parent) as entries:
            for entry in list(entries):
                for prefix in prefixes:
                    pid = entry.name[len(prefix):]
                    if entry.name.startswith(prefix) and pid.isascii() and pid.isdigit() and not _alive(int(pid)):
                        shutil.rmtree(entry.path, ignore_errors=True)

    def commit(self, *, status: str = "ok") -> Path:
        """Write ``run.json`` (command, arguments, scenario hash, version, times, every file's
        SHA-256) and put the folder in place of ``out`` (empty, new, or a previous run: checked
        by :meth:`open`); returns ``out``."""
        out = Path(self.out).resolve()
        try:
            version = metadata.version("fjrm-cg")
        except metadata.PackageNotFoundError:
            version = "unknown"
        manifest = {
            "command": self.command, "arguments": list(self.argv), "status": status,
            "scenario_sha256": (hashlib.sha256(self.scenario_text.encode()).hexdigest()
                                if self.scenario_text is not None else None),
            "version": version, "python": sys.version.split()[0],
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(self.started)),
            "ended": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime()),
            "files": file_hashes(self.path),
        }
        write_json_atomic(self.path / RUN_MANIFEST, manifest)
        # Under the lock, again: a file the user put in --out during the run is never deleted.
        problem = _foreign_contents(out)
        if problem is not None:
            kept = self._keep_beside(out)
            raise OutputError(f"--out {self.out}: changed during the run: it now {problem}; nothing was deleted, "
                              f"the new run is in {kept}")
        if out.is_dir():
            _carry_mode_and_owner(out, self.path)
        if out.is_dir() and _exchange(self.path, out):
            self._remove_previous(self.path)                  # now the previous run
        else:
            old = out.parent / _OLD.format(name=out.name, pid=os.getpid())
            if out.is_dir():
                os.replace(out, old)
            os.replace(self.path, out)
            self._remove_previous(old)
        self.path = None
        self._release()
        return Path(self.out)

    def _keep_beside(self, out: Path) -> Path:
        """Rename the staging folder to a visible sibling ``NAME.new-<stamp>`` of ``out`` (never
        over an existing path) and release the lock; returns the sibling."""
        stamp = time.strftime("%Y%m%d-%H%M%S")
        kept = out.parent / _KEPT.format(name=out.name, stamp=stamp)
        k = 1
        while os.path.lexists(kept):
            k += 1
            kept = out.parent / _KEPT.format(name=out.name, stamp=f"{stamp}-{k}")
        os.rename(self.path, kept)
        self.path = None            # so discard() removes nothing
        self._release()
        return kept

    @staticmethod
    def _remove_previous(previous: Path) -> None:
        """Delete the replaced run, checked once more: a file that appeared between the check
        and the swap keeps the whole previous folder (renamed ``NAME.previous-<stamp>``, with a
        warning) instead."""
        if _foreign_contents(previous) is None:
            shutil.rmtree(previous, ignore_errors=True)
            return
        name = previous.name.split(".partial-")[0].split(".old-")[0].lstrip(".")
        kept = previous.parent / f"{name}.previous-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
        os.rename(previous, kept)
        logging.getLogger("fjrm_cg.io.rundir").warning("files appeared in the replaced run during the swap; it is "
                                                    "kept whole in %s", kept)

    def discard(self) -> None:
        """Remove the staging folder (if :meth:`open` made one): ``out`` keeps the previous whole run."""
        if self.path is not None:
            shutil.rmtree(self.path, ignore_errors=True)
        self._release()
