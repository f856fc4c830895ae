"""OutputSet fsyncs every file once before putting it in place: the files it wrote itself when
writing them, the ones another writer wrote to its staged path at commit."""

from __future__ import annotations

import os
import stat
from collections import Counter
from pathlib import Path

import pytest

from gcsplan.atomicio import OutputSet


def _count_file_fsyncs(monkeypatch: pytest.MonkeyPatch) -> Counter[str]:
    synced: Counter[str] = Counter()
    real = os.fsync

    def fsync(fd: int) -> None:
        if stat.S_ISREG(os.fstat(fd).st_mode):
            synced[os.readlink(f"/proc/self/fd/{fd}").rsplit("/", 1)[-1]] += 1
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    return synced


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc to name an fd")
def test_each_file_is_fsynced_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    synced = _count_file_fsyncs(monkeypatch)
    out = OutputSet(tmp_path / "out")
    out.write_text("a.txt", "one\n")
    out.path("b.txt").write_text("two\n")  # a writer of its own
    out.write_text("c.txt", "three\n")
    out.path("c.txt").write_text("three, rewritten\n")  # staged again by another writer: synced at commit
    out.commit()
    assert synced == Counter({"a.txt": 1, "b.txt": 1, "c.txt": 2})
    assert (tmp_path / "out" / "c.txt").read_text() == "three, rewritten\n"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.txt", "b.txt", "c.txt"]
