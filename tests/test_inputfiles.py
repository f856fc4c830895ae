"""gcsplan.inputfiles: size-limited reading of the user's files and values cut for messages."""

from __future__ import annotations

import os
import socket

import pytest

from gcsplan.errors import InputError, ScenarioError
from gcsplan.inputfiles import MAX_QUOTED_CHARS, quote_value, read_input_bytes


def test_a_file_is_read_whole(tmp_path):
    (tmp_path / "a.toml").write_bytes(b"x = 1\n")
    assert read_input_bytes(tmp_path / "a.toml", what="scenario") == b"x = 1\n"


def test_one_byte_over_the_limit_is_refused_naming_the_file(tmp_path):
    (tmp_path / "big").write_bytes(b"x" * 1025)
    assert read_input_bytes(tmp_path / "big", max_bytes=1025) == b"x" * 1025
    with pytest.raises(ScenarioError, match=r"^.*big: larger than 0 MiB; not a scenario gcsplan reads$"):
        read_input_bytes(tmp_path / "big", what="scenario", max_bytes=1024, error=ScenarioError)


def test_an_endless_device_is_refused():
    with pytest.raises(InputError, match="/dev/zero: larger than 1 MiB"):
        read_input_bytes("/dev/zero", max_bytes=1024 * 1024)


@pytest.mark.parametrize("kind", ["dir", "missing", "fifo", "socket"])
def test_what_is_not_a_regular_file_is_one_line(tmp_path, kind):
    path = tmp_path / "x"
    expected = {"dir": "is a directory, not a mission file", "missing": "no such mission file",
                "fifo": "is a named pipe, not a mission file", "socket": "is a socket, not a mission file"}[kind]
    sock = None
    if kind == "dir":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)  # opening it would block: refused before
    elif kind == "socket":
        sock = socket.socket(socket.AF_UNIX)
        sock.bind(str(path))
    try:
        with pytest.raises(InputError) as info:
            read_input_bytes(path, what="mission file")
    finally:
        if sock is not None:
            sock.close()
    assert str(info.value) == f"{path}: {expected}"


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads every file")
def test_an_unreadable_file_is_one_line(tmp_path):
    path = tmp_path / "secret"
    path.write_text("x")
    path.chmod(0)
    with pytest.raises(InputError, match="secret: permission denied reading the file"):
        read_input_bytes(path)


def test_quote_value_cuts_and_says_how_long():
    assert quote_value(3.5) == "3.5"
    long = "a" * 1_000_000
    quoted = quote_value(long)
    assert len(quoted) < MAX_QUOTED_CHARS + 30 and quoted.endswith("... (1000000 characters)")
    assert quote_value(list(range(100))).endswith("(100 items)")
    assert quote_value(b"\x00" * 100).endswith("(100 bytes)")
