"""File input and output at the tools' boundary.

Output is atomic: :func:`atomic_write` writes a temporary file beside the target and
renames it, so a reader never sees a half-written file; :class:`OutputSet` does the
same for all the files of one command together (all appear, or none). Input files are
read by :func:`read_input_text` only: regular files, size-capped. :func:`safe_name`
makes a user's name (a scenario's) into a path component that cannot escape.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Callable
from contextlib import suppress
from pathlib import Path
from typing import Any

import numpy as np

from auvcommon.errors import UserError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: outputs are not locked
    fcntl = None  # type: ignore[assignment]


def atomic_write(path: str | os.PathLike[str], writer: Callable[[Path], object]) -> Path:
    """Call ``writer(tmp_path)`` for a temporary file in the target folder, then rename it.

    The temporary file keeps the target's suffix so that writers which pick a format
    from the extension (matplotlib, ffmpeg) behave. On any exception the temporary file
    is removed and the target is left untouched.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        writer(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    def writer(tmp: Path) -> None:
        tmp.write_text(text, encoding="utf-8")

    return atomic_write(path, writer)


def to_jsonable(obj: Any) -> Any:
    """Plain JSON types from numpy scalars/arrays, tuples and paths; NaN and inf become None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically (NaN is refused)."""
    text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    return atomic_write_text(path, text)


# ---------------------------------------------------------------------------------------
# reading inputs

#: The largest input file (scenario TOML, plan JSON) the tools read.
MAX_INPUT_BYTES = 64 * 1024 * 1024


def read_input_text(path: str | os.PathLike[str], what: str, error: type[UserError], *,
                    max_bytes: int = MAX_INPUT_BYTES, missing: str | None = None) -> str:
    """The text of a small UTF-8 input file, or ``error`` with one sentence.

    Only a regular file is read (a FIFO would hang, ``/dev/zero`` would never end), at
    most ``max_bytes`` of it; a UTF-8 byte-order mark is dropped. ``what`` names the file
    in messages ("plan file"); ``missing`` replaces the message for a file that is not
    there.
    """
    name = _quoted(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(missing or f"{what} {name} does not exist") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        raise error(f"cannot read {what} {name}: {_reason(exc)}") from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"cannot read {what} {name}: it is not a regular file")
    limit = f"{max_bytes / 2**20:g} MiB"
    if st.st_size > max_bytes:
        raise error(f"{what} {name} is larger than {limit}")
    try:
        # O_NONBLOCK: a file swapped for a FIFO after the check still cannot hang the open
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise error(f"cannot read {what} {name}: it is not a regular file")
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"cannot read {what} {name}: {_reason(exc)}") from None
    if len(data) > max_bytes:
        raise error(f"{what} {name} is larger than {limit}")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"cannot read {what} {name}: not UTF-8 text (bad byte at offset "
                    f"{exc.start})") from None


def is_dir(path: str | os.PathLike[str]) -> bool:
    """``os.path.isdir``: False, not an error, for a path too long or holding a NUL byte."""
    return os.path.isdir(path)


def exists(path: str | os.PathLike[str]) -> bool:
    """``os.path.lexists``: False, not an error, for a path the OS cannot take."""
    return os.path.lexists(path)


def _quoted(path: str | os.PathLike[str]) -> str:
    text = repr(os.fspath(path))
    return text if len(text) <= 120 else text[:80] + "..." + text[-30:]


def _reason(exc: BaseException) -> str:
    return (exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)) or \
        type(exc).__name__


# ---------------------------------------------------------------------------------------
# names that become paths

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
#: The longest folder or file stem :func:`safe_name` makes.
SAFE_NAME_MAX = 64


def safe_name(name: str, *, fallback: str = "unnamed") -> str:
    """``name`` as one harmless path component: ``[A-Za-z0-9._-]``, at most 64 characters.

    Runs of other characters (separators, NUL, spaces, non-ASCII) become ``-``; leading
    dots and dashes are dropped, so the result is never ``.``, ``..``, hidden or an
    option. An empty result is ``fallback``.
    """
    text = _UNSAFE.sub("-", name).lstrip(".-")[:SAFE_NAME_MAX].rstrip(".-")
    return text or fallback


# ---------------------------------------------------------------------------------------
# a command's outputs: all of them or none

STAGE_PREFIX = ".auvsim-stage-"
LOCK_PREFIX = ".auvsim-lock-"  # + the target's name: held while a command writes it


class OutputSet:
    """The output files of one command, committed together or not at all.

    :meth:`stage` checks, before any work, that a target can be written (its folder can
    be made and written, its name is not too long, it is not a directory) and returns the
    path to write it at: the target's own name inside a hidden staging folder beside the
    target, so files of one folder keep their names relative to each other (run.json
    still names ``trajectory.npz``). Leaving the ``with`` block normally commits: every
    staged file is renamed onto its target (and every :meth:`remove` is done), undone
    again if a rename fails. Leaving it by an exception, a signal included, removes the
    staging folders and any folder :meth:`stage` created; targets are left as they were.
    An ``OSError`` raised inside the block becomes a one-line :class:`UserError`.

    Each staged target is locked (``flock`` on a hidden ``.auvsim-lock-<name>`` beside
    it, removed again on leaving) until the set is left: a second command staging the
    same target meanwhile gets a one-line :class:`UserError` naming the first one's
    process, so two runs into one folder can never mix their files.
    """

    def __init__(self) -> None:
        self._staged: dict[Path, Path] = {}  # target -> staged path
        self._removed: list[Path] = []
        self._stages: dict[Path, Path] = {}  # folder -> its staging folder
        self._made: list[Path] = []  # folders created here, outermost first
        self._locks: list[tuple[Path, int]] = []  # lock file, its descriptor

    def __enter__(self) -> OutputSet:
        return self

    def stage(self, target: str | os.PathLike[str], label: str = "output") -> Path:
        """Check that ``target`` can be written; the temporary path to write it at."""
        target = Path(target)
        key = _absolute(target)
        if key in self._staged:
            return self._staged[key]
        where = f"{label} {_quoted(target)}"
        try:
            if target.name in ("", ".", "..") or target.is_dir():
                raise UserError(f"{where} is a directory; give a file name")
            folder = key.parent
            self._make_folder(folder)
            self._lock(key, where)
            stage = self._stages.get(folder)
            if stage is None:
                stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=folder))
                self._stages[folder] = stage
            staged = stage / target.name
            probe = stage / f".{target.name}.{'p' * 14}"  # longer than atomic_write's temp
            with open(probe, "wb") as f:
                f.write(b"\0" * 4096)
            probe.unlink()
        except OSError as exc:
            raise UserError(f"cannot write {where}: {_reason(exc)}") from None
        except ValueError as exc:  # a NUL byte in the path
            raise UserError(f"cannot write {where}: {exc}") from None
        self._staged[key] = staged
        return staged

    def drop(self, target: str | os.PathLike[str]) -> None:
        """Give up a staged target: it is neither written nor touched at commit."""
        staged = self._staged.pop(_absolute(Path(target)), None)
        if staged is not None:
            staged.unlink(missing_ok=True)

    def remove(self, target: str | os.PathLike[str]) -> None:
        """Delete ``target`` (if there) when the set is committed: a stale earlier output."""
        self._removed.append(_absolute(Path(target)))

    def _lock(self, target: Path, where: str) -> None:
        """Hold the lock of ``target`` until the set is left (see the class docstring)."""
        if fcntl is None:  # pragma: no cover - not POSIX
            return
        path = target.parent / f"{LOCK_PREFIX}{target.name}"
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode("ascii", "replace").strip()
                os.close(fd)
                by = f" (process {holder})" if holder.isdigit() else ""
                raise UserError(f"{where} is being written by another auvsim command{by}; "
                                f"wait for it to finish or write elsewhere") from None
            try:  # its last holder may have removed it between our open and flock
                same = os.fstat(fd).st_ino == os.stat(path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode("ascii"))
        self._locks.append((path, fd))

    def _unlock(self) -> None:
        for path, fd in reversed(self._locks):
            with suppress(OSError):
                path.unlink()  # still held: a waiting opener sees it gone and retries
            os.close(fd)
        self._locks.clear()

    def _make_folder(self, folder: Path) -> None:
        missing = []
        for p in (folder, *folder.parents):
            if p.is_dir():
                break
            missing.append(p)
        for p in reversed(missing):
            p.mkdir()
            self._made.append(p)

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: Any) -> None:
        try:
            if exc is None:
                self._commit()
        except OSError as err:
            exc = err
        finally:
            self._discard()
        if isinstance(exc, OSError):
            raise UserError(f"cannot write {self._where(exc)}: {_reason(exc)}") from None

    def _commit(self) -> None:
        done: list[tuple[Path, Path | None, bool]] = []  # target, its backup, replaced
        try:
            for target, path in self._staged.items():
                if not path.exists():
                    raise RuntimeError(f"output {str(target)!r} was staged but not written")
            items: list[tuple[Path, Path | None]] = list(self._staged.items())
            items += [(t, None) for t in self._removed if t not in self._staged]
            for target, staged in items:
                backup: Path | None = None
                if os.path.lexists(target):
                    stage = self._stages.get(target.parent)
                    if stage is None:
                        stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=target.parent))
                        self._stages[target.parent] = stage
                    backup = stage / f".previous.{target.name}"
                    os.replace(target, backup)
                done.append((target, backup, False))
                if staged is not None:
                    os.replace(staged, target)
                    done[-1] = (target, backup, True)
        except BaseException:
            for target, backup, replaced in reversed(done):
                if replaced:
                    target.unlink(missing_ok=True)
                if backup is not None:
                    os.replace(backup, target)
            raise
        self._made.clear()  # the folders now hold the outputs

    def _discard(self) -> None:
        self._unlock()
        for stage in self._stages.values():
            shutil.rmtree(stage, ignore_errors=True)
        self._stages.clear()
        for folder in reversed(self._made):
            try:
                folder.rmdir()
            except OSError:
                pass  # not empty: something else wrote there meanwhile
        self._made.clear()

    def _where(self, exc: OSError) -> str:
        name = exc.filename
        if isinstance(name, (str, os.PathLike)):
            p = _absolute(Path(os.fsdecode(name)))
            for target, staged in self._staged.items():
                if p == _absolute(staged):
                    return _quoted(target)
            for folder, stage in self._stages.items():
                if p.parent == _absolute(stage):
                    return f"to {_quoted(folder)}"
            return _quoted(p)
        return "the outputs"

    def __del__(self) -> None:  # pragma: no cover - a set never entered as a context
        if self._stages or self._locks:
            self._discard()


def _absolute(p: Path) -> Path:
    return Path(os.path.abspath(p))
