"""Atomic output: one file at a time, or a whole set of files put in place together.

:func:`write_bytes_atomic` / :func:`write_text_atomic` write a temporary file next to the
target, fsync it and rename it over the target: a failure at any point leaves the old file
(or none) and no temporary file; a reader never sees a half-written file.

:class:`OutputSet` does the same for every file one command writes into one directory (the
mission files, trajectory, summary, plots and report of ``gcsplan plan``)::

    with OutputSet("out") as outputs:
        outputs.write_text("summary.json", text)
        write_mission(mission, outputs.path("mission.plan"))  # a writer of its own, into the staging
        final_paths = outputs.commit()
    # leaving the block without commit() (an exception, Ctrl-C, SIGTERM) discards every staged file

Every file is first written into a private staging directory ``.gcsplan-staging-XXXXXXXX`` made
inside the target directory when it exists, else next to it (in its parent, which is created if
needed): the same filesystem, so each move is one ``rename(2)``.  :meth:`OutputSet.commit` then

* when the target directory did not exist: renames the staging directory to it, one atomic
  step (a reader sees no directory or the complete one);
* when it exists: moves the staged files into it one by one.  An old file of the same name is
  first hard-linked aside (renamed aside where the filesystem has no hard links), so each name
  always holds its old or its new version; a failed move puts back every file already moved
  (the old version, or removes a file that was new).  Files in the directory that this set does
  not write are never touched.

The remaining window, honestly: the moves into an existing directory are N renames, not one
atomic step, so a reader *during* the commit (microseconds to milliseconds) can see some new
files next to old ones, and a SIGKILL or power cut in that window leaves such a mix and the
staging directory (the old versions of the moved files inside it); the staging name starts
with :data:`STAGING_PREFIX`, so such a leftover is recognisable.  SIGINT and SIGTERM arriving
while a temporary file or directory is made, during the moves or during the clean-up are held
until that step has finished (when called from the main thread), then delivered: a signal
never leaves a temporary file, and one that arrives during the moves finds the complete new
set in place.  File permissions are what a plain ``open(path, "w")`` gives (``0o666`` less
the umask), a new directory's ``0o777`` less the umask.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

__all__ = ["OutputSet", "STAGING_PREFIX", "write_bytes_atomic", "write_text_atomic"]

#: Name prefix of the staging directories :class:`OutputSet` makes (a leftover one after a
#: SIGKILL can be deleted).
STAGING_PREFIX = ".gcsplan-staging-"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _write_all(fd: int, data: bytes) -> None:
    """Write every byte of ``data`` to the file descriptor ``fd`` (the one place output bytes are written)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _fsync_dir(path: Path) -> None:
    """fsync the directory ``path`` so the renames in it are on disk (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _naming(exc: OSError, path: Path) -> OSError:
    """``exc`` (same class and errno) reporting ``path`` as its file name instead of a temporary one."""
    if exc.errno is None:
        return exc
    renamed = type(exc)(exc.errno, exc.strerror or os.strerror(exc.errno), str(path))
    return renamed


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and return the path.

    Creates the parent directory if needed.  Raises ``OSError`` naming ``path`` (not the
    temporary file) on failure, after removing the temporary file; a KeyboardInterrupt
    removes it too.
    """
    target = Path(path)
    tmp: str | None = None
    fd = -1
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with _signals_held():  # a signal between making the file and knowing its name would leave it
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
        _write_all(fd, data)
        os.fsync(fd)
        fd, closing = -1, fd
        os.close(closing)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException as exc:
        if fd >= 0:
            os.close(fd)
        if tmp is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _naming(exc, target) from None
        raise
    return target


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically and return the path."""
    return write_bytes_atomic(path, text.encode("utf-8"))


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM for the block, then deliver what arrived to the handlers of before.

    Only the main thread can set signal handlers; elsewhere the block runs unprotected.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    arrived: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        arrived.append(signum)

    wanted = [s for s in (signal.SIGINT, getattr(signal, "SIGTERM", None)) if s is not None]
    before: dict[int, Any] = {}
    try:
        for signum in wanted:
            if signal.getsignal(signum) is not None:  # None: a handler set outside Python, left alone
                before[signum] = signal.signal(signum, hold)
        yield
    finally:
        for signum, handler in before.items():
            signal.signal(signum, handler)
        for signum in dict.fromkeys(arrived):
            signal.raise_signal(signum)


class OutputSet:
    """The files one command writes into ``directory``, put in place all together or not at all.

    ``directory``: the output directory (made by :meth:`commit` if it does not exist).  A
    file is added with :meth:`write_bytes` / :meth:`write_text`, or written by another writer at
    :meth:`path` (the staged location of a name).  :meth:`commit` puts every added file in place
    and returns their final paths in the order they were added; leaving the ``with`` block
    without it (or calling :meth:`discard`) removes the staging and every directory this set
    created.  See the module docstring for what a failure leaves.  Every ``OSError`` raised
    names the final file or directory, never the staging directory.
    """

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.directory = Path(directory)
        self._names: list[str] = []
        self._synced: set[str] = set()  # staged by write_bytes and fsynced there since
        self._staging: Path | None = None
        self._created: list[Path] = []  # parents this set created, innermost last
        self._done = False

    # ------------------------------------------------------------------ staging

    def __enter__(self) -> OutputSet:
        self.open()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if not self._done:
            self.discard()

    def _staging_dir(self) -> Path:
        self.open()
        if self._staging is None:
            raise ValueError("OutputSet: the set is already committed or discarded")
        return self._staging

    def open(self) -> None:
        """Make the staging directory (and the target's missing parents); OSError naming the target."""
        if self._staging is not None or self._done:
            return
        target = self.directory
        if target.exists() and not target.is_dir():
            raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(target))
        home = target if target.is_dir() else target.parent
        missing = []
        probe = home
        while not probe.exists():
            missing.append(probe)
            if probe.parent == probe:
                break
            probe = probe.parent
        try:
            with _signals_held():  # a signal between making a directory and recording it would leave it
                for parent in reversed(missing):
                    parent.mkdir()
                    self._created.append(parent)
                self._staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=home))
        except BaseException as exc:  # a held signal is delivered after the staging exists
            if self._staging is not None:
                shutil.rmtree(self._staging, ignore_errors=True)
                self._staging = None
            self._remove_created()
            if isinstance(exc, OSError):
                raise _naming(exc, target) from None
            raise

    def _stage(self, name: str) -> Path:
        if self._done:
            raise ValueError(f"OutputSet: {name!r}: the set is already committed or discarded")
        if not name or name in (".", "..") or os.sep in name or (os.altsep and os.altsep in name):
            raise ValueError(f"OutputSet: name: expected a plain file name, got {name!r}")
        if name.startswith(STAGING_PREFIX):
            raise ValueError(f"OutputSet: name: {name!r} is reserved for staging")
        staging = self._staging_dir()
        if name not in self._names:
            self._names.append(name)
        self._synced.discard(name)
        return staging / name

    def path(self, name: str) -> Path:
        """The staged location of the file ``name`` (added to the set), for a writer of its own to write."""
        return self._stage(name)

    def final_path(self, name: str) -> Path:
        """Where the file ``name`` lands: ``directory / name``."""
        return self.directory / name

    def write_bytes(self, name: str, data: bytes) -> Path:
        """Stage ``data`` as the file ``name`` (fsynced); return its final path.  OSError names the final path."""
        staged = self._stage(name)
        try:
            fd = os.open(staged, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
            try:
                _write_all(fd, data)
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as exc:
            raise _naming(exc, self.final_path(name)) from None
        self._synced.add(name)
        return self.final_path(name)

    def write_text(self, name: str, text: str) -> Path:
        """Stage ``text`` (UTF-8) as the file ``name``; return its final path."""
        return self.write_bytes(name, text.encode("utf-8"))

    # ------------------------------------------------------------------ commit

    def commit(self) -> list[Path]:
        """Put every staged file in place; return the final paths in the order they were added.

        Raises OSError naming the file (or directory) that could not be put in place, after
        putting back every file already moved and removing the staging.
        """
        staging = self._staging_dir()
        try:  # the slow part (fsync), before signals are held
            for name in self._names:  # a writer of its own may also have failed to write its file
                if name not in self._synced:  # write_bytes's own files are on disk already
                    self._fsync_file(staging, name)
            _fsync_dir(staging)
        except BaseException:
            self.discard()
            raise
        with _signals_held():
            try:
                if not self.directory.exists():
                    self._commit_new(staging)
                else:
                    self._commit_into(staging)
            except BaseException:
                self._discard_now()
                raise
            self._done = True
            self._staging = None
            shutil.rmtree(staging, ignore_errors=True)
            _fsync_dir(self.directory)
        return [self.final_path(name) for name in self._names]

    def _fsync_file(self, staging: Path, name: str) -> None:
        try:
            fd = os.open(staging / name, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as exc:
            raise _naming(exc, self.final_path(name)) from None

    def _commit_new(self, staging: Path) -> None:
        """The target does not exist: the staging directory becomes it (one rename)."""
        os.chmod(staging, 0o777 & ~_umask())
        try:
            os.rename(staging, self.directory)
        except OSError as exc:
            if exc.errno in (errno.EEXIST, errno.ENOTEMPTY) and self.directory.is_dir():
                os.chmod(staging, 0o700)
                self._commit_into(staging)  # made meanwhile by someone else: move file by file
                return
            raise _naming(exc, self.directory) from None
        self._staging = self.directory  # nothing left to clean up
        _fsync_dir(self.directory.parent)

    def _commit_into(self, staging: Path) -> None:
        """The target exists: move file by file, old versions kept aside in the staging, rolled back on failure."""
        aside = staging / _ASIDE
        moved: list[tuple[str, bool]] = []
        try:
            for name in self._names:
                final = self.final_path(name)
                try:
                    had_old = os.path.lexists(final)
                    if had_old:
                        if final.is_dir() and not final.is_symlink():
                            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(final))
                        aside.mkdir(exist_ok=True)
                        _keep_aside(final, aside / name)
                    os.replace(staging / name, final)
                except OSError as exc:
                    raise _naming(exc, final) from None
                moved.append((name, had_old))
        except BaseException:
            for name, had_old in reversed(moved):
                with contextlib.suppress(OSError):
                    if had_old:
                        os.replace(aside / name, self.final_path(name))
                    else:
                        os.unlink(self.final_path(name))
            raise

    # ------------------------------------------------------------------ discard

    def discard(self) -> None:
        """Remove the staging (every staged file) and the directories this set created; idempotent."""
        with _signals_held():
            self._discard_now()

    def _discard_now(self) -> None:
        self._done = True
        staging, self._staging = self._staging, None
        if staging is not None and staging != self.directory:
            _rmtree_restoring(staging, self.directory)
        self._remove_created()

    def _remove_created(self) -> None:
        for parent in reversed(self._created):
            with contextlib.suppress(OSError):
                parent.rmdir()  # only if still empty
        self._created = []


_ASIDE = STAGING_PREFIX + "old"  # inside the staging: the old versions of the files moved in


def _keep_aside(final: Path, kept: Path) -> None:
    """Keep the old file ``final`` at ``kept``: a hard link (``final`` stays in place), else a rename."""
    try:
        os.link(final, kept, follow_symlinks=False)
    except OSError:
        os.replace(final, kept)


def _rmtree_restoring(staging: Path, directory: Path) -> None:
    """Remove ``staging``; an old version kept aside whose name is missing in ``directory`` is put back first."""
    aside = staging / _ASIDE
    if aside.is_dir():
        for kept in aside.iterdir():
            if not os.path.lexists(directory / kept.name):
                with contextlib.suppress(OSError):
                    os.replace(kept, directory / kept.name)
    shutil.rmtree(staging, ignore_errors=True)

