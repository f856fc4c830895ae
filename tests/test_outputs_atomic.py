"""gcsplan.atomicio.OutputSet: a command's files land all together or not at all.

Faults are injected in-process: a full disk at the k-th write (``_write_all``), a failed
rename at the k-th move (``os.replace``), a filesystem without hard links, a signal in the
middle of the commit.  After each, the directory holds the old set or the complete new one,
the user's other files untouched, and no staging directory.
"""

from __future__ import annotations

import errno
import os
import signal
import stat

import pytest

import gcsplan.atomicio as atomicio
from gcsplan.atomicio import STAGING_PREFIX, OutputSet, write_bytes_atomic

NAMES = ("a.waypoints", "b.plan", "c.csv", "d.json")


def _listing(directory):
    return {p.name: p.read_bytes() for p in directory.iterdir()}


def _old_set(directory):
    directory.mkdir()
    for name in NAMES[:3]:  # d.json is new in the new set
        (directory / name).write_bytes(b"old " + name.encode())
    (directory / "notes.txt").write_bytes(b"the user's own file")
    return _listing(directory)


def _write_new_set(outputs):
    for name in NAMES:
        outputs.write_text(name, f"new {name}\n")


def _new_set():
    return {name: f"new {name}\n".encode() for name in NAMES}


def _write_and_commit(out, extra=None):
    """Stage the new set (and ``extra``, a staged name nobody writes) in ``out`` and commit it."""
    with OutputSet(out) as outputs:
        _write_new_set(outputs)
        if extra is not None:
            outputs.path(extra)
        return outputs.commit()


def _full_disk_after(monkeypatch, writes):
    real = atomicio._write_all
    calls = []

    def write_all(fd, data):
        calls.append(fd)
        if len(calls) > writes:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd, data)

    monkeypatch.setattr(atomicio, "_write_all", write_all)


def test_a_new_directory_appears_complete(tmp_path):
    out = tmp_path / "deep" / "out"
    old = os.umask(0o022)
    try:
        with OutputSet(out) as outputs:
            _write_new_set(outputs)
            assert not out.exists()  # nothing visible before the commit
            assert outputs.commit() == [out / name for name in NAMES]
    finally:
        os.umask(old)
    assert _listing(out) == _new_set()
    assert stat.S_IMODE(out.stat().st_mode) == 0o755
    assert all(stat.S_IMODE((out / n).stat().st_mode) == 0o644 for n in NAMES)
    assert sorted(p.name for p in (tmp_path / "deep").iterdir()) == ["out"]


def test_an_existing_directory_keeps_the_users_other_files(tmp_path):
    out = tmp_path / "out"
    before = _old_set(out)
    with OutputSet(out) as outputs:
        _write_new_set(outputs)
        outputs.commit()
    assert _listing(out) == {**_new_set(), "notes.txt": before["notes.txt"]}


@pytest.mark.parametrize("writes", range(len(NAMES)))
def test_a_full_disk_at_any_write_leaves_the_old_set(tmp_path, monkeypatch, writes):
    out = tmp_path / "out"
    before = _old_set(out)
    _full_disk_after(monkeypatch, writes)
    with pytest.raises(OSError, match="No space left") as info:
        _write_and_commit(out)
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(out / NAMES[writes])
    assert _listing(out) == before


@pytest.mark.parametrize("writes", range(len(NAMES)))
def test_a_full_disk_at_any_write_leaves_no_new_directory(tmp_path, monkeypatch, writes):
    out = tmp_path / "new" / "out"
    _full_disk_after(monkeypatch, writes)
    with pytest.raises(OSError, match="No space left"):
        _write_and_commit(out)
    assert list(tmp_path.iterdir()) == []  # not even the parent it made


@pytest.mark.parametrize("hard_links", [True, False], ids=["hard-links", "no-hard-links"])
@pytest.mark.parametrize("failing_move", range(len(NAMES)))
def test_a_failed_move_puts_back_every_file_already_moved(tmp_path, monkeypatch, failing_move, hard_links):
    out = tmp_path / "out"
    before = _old_set(out)
    with OutputSet(out) as outputs:
        _write_new_set(outputs)
        real_replace = os.replace
        moves = []

        def replace(src, dst):
            if os.fspath(dst).startswith(str(out / "")) and STAGING_PREFIX not in os.fspath(dst):
                moves.append(dst)  # a move into place, not a keep-aside or a roll-back
                if len(moves) == failing_move + 1:
                    raise OSError(errno.EIO, os.strerror(errno.EIO))
            real_replace(src, dst)

        monkeypatch.setattr(os, "replace", replace)
        if not hard_links:
            def no_link(*args, **kwargs):
                raise OSError(errno.EPERM, os.strerror(errno.EPERM))

            monkeypatch.setattr(os, "link", no_link)
        with pytest.raises(OSError, match="Input/output error") as info:
            outputs.commit()
        monkeypatch.undo()
    assert info.value.errno == errno.EIO and info.value.filename == str(out / NAMES[failing_move])
    assert _listing(out) == before


def test_a_directory_where_an_output_file_goes_is_named(tmp_path):
    out = tmp_path / "out"
    before = _old_set(out)
    (out / "d.json").mkdir()
    with pytest.raises(IsADirectoryError) as info:
        _write_and_commit(out)
    assert info.value.filename == str(out / "d.json")
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


def test_a_file_where_the_directory_goes_is_named(tmp_path):
    target = tmp_path / "out"
    target.write_bytes(b"x")
    with pytest.raises(NotADirectoryError) as info, OutputSet(target):
        pass
    assert info.value.filename == str(target)
    with pytest.raises(NotADirectoryError) as info, OutputSet(target / "sub"):
        pass
    assert info.value.filename == str(target / "sub")
    assert target.read_bytes() == b"x" and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_an_unwritable_directory_is_named(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        with pytest.raises(PermissionError) as info, OutputSet(out):
            pass
    finally:
        out.chmod(0o755)
    assert info.value.filename == str(out)


def test_an_exception_before_the_commit_discards_everything(tmp_path):
    out = tmp_path / "out"
    before = _old_set(out)
    def interrupted():
        with OutputSet(out) as outputs:
            _write_new_set(outputs)
            (outputs.path("e.txt")).write_text("by a writer of its own")
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        interrupted()
    assert _listing(out) == before


def test_a_writer_of_its_own_writes_at_the_staged_path(tmp_path):
    out = tmp_path / "out"
    with OutputSet(out) as outputs:
        staged = outputs.path("own.txt")
        assert staged.parent.name.startswith(STAGING_PREFIX) and not staged.exists()
        staged.write_text("mine")
        assert outputs.commit() == [out / "own.txt"]
    assert _listing(out) == {"own.txt": b"mine"}


def test_a_staged_path_nobody_wrote_fails_the_commit_naming_it(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(FileNotFoundError) as info:
        _write_and_commit(out, extra="never.txt")
    assert info.value.filename == str(out / "never.txt")
    assert not out.exists()


@pytest.mark.parametrize("name", ["", ".", "..", "a/b", f"{STAGING_PREFIX}old"])
def test_names_must_be_plain_file_names(tmp_path, name):
    with OutputSet(tmp_path) as outputs, pytest.raises(ValueError, match="OutputSet: name: "):
        outputs.write_text(name, "x")
    assert list(tmp_path.iterdir()) == []


def test_a_signal_during_the_commit_is_delivered_after_it(tmp_path, monkeypatch):
    out = tmp_path / "out"
    _old_set(out)
    real_replace = os.replace

    def replace(src, dst):
        if os.fspath(dst) == str(out / NAMES[0]):
            signal.raise_signal(signal.SIGINT)  # Ctrl-C at the first move
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        _write_and_commit(out)
    monkeypatch.undo()
    listing = _listing(out)
    assert {n: listing[n] for n in NAMES} == _new_set()  # the whole new set, then the interrupt
    assert STAGING_PREFIX not in "".join(listing)


def test_a_committed_set_takes_no_more_files(tmp_path):
    with OutputSet(tmp_path / "out") as outputs:
        outputs.write_text("a.txt", "a")
        outputs.commit()
        with pytest.raises(ValueError, match="already committed"):
            outputs.write_text("b.txt", "b")
    assert _listing(tmp_path / "out") == {"a.txt": b"a"}


def test_write_bytes_atomic_names_the_target_not_its_temporary_file(tmp_path, monkeypatch):
    target = tmp_path / "a.png"
    target.write_bytes(b"old")
    _full_disk_after(monkeypatch, 0)
    with pytest.raises(OSError, match="No space left") as info:
        write_bytes_atomic(target, b"new")
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(target)
    assert _listing(tmp_path) == {"a.png": b"old"}


def test_a_signal_while_the_staging_is_made_leaves_nothing(tmp_path, monkeypatch):
    import tempfile

    real_mkdtemp = tempfile.mkdtemp

    def mkdtemp(*args, **kwargs):
        made = real_mkdtemp(*args, **kwargs)
        signal.raise_signal(signal.SIGINT)  # Ctrl-C just after the directory exists
        return made

    monkeypatch.setattr(tempfile, "mkdtemp", mkdtemp)
    with pytest.raises(KeyboardInterrupt), OutputSet(tmp_path / "new" / "out"):
        pytest.fail("the block must not run")
    assert list(tmp_path.iterdir()) == []


def test_a_signal_while_a_temporary_file_is_made_leaves_nothing(tmp_path, monkeypatch):
    import tempfile

    real_mkstemp = tempfile.mkstemp

    def mkstemp(*args, **kwargs):
        made = real_mkstemp(*args, **kwargs)
        signal.raise_signal(signal.SIGINT)
        return made

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    with pytest.raises(KeyboardInterrupt):
        write_bytes_atomic(tmp_path / "a.png", b"new")
    assert list(tmp_path.iterdir()) == []
