"""Reading the user's input files with a size limit, and quoting their values in messages.

Every reader of a user's file (scenario, mission, DEM text, parameter file) goes through
:func:`read_input_bytes`, so a directory, a missing file, an unreadable file or an endless
stream such as ``/dev/zero`` gets one line naming the file instead of a traceback or a
process that eats the memory.  :func:`quote_value` cuts a value echoed into an error line to a
length a terminal can show.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import InputError

__all__ = [
    "MAX_INPUT_BYTES",
    "MAX_QUOTED_CHARS",
    "quote_value",
    "read_input_bytes",
]

#: Largest text input file read, bytes (64 MiB).  A scenario is a few kB, a mission of the
#: largest size an autopilot holds (65 535 items) a few MB, a CSV of scattered heights tens of MB.
MAX_INPUT_BYTES = 64 * 1024 * 1024

#: Longest repr of a value quoted in an error message, characters.
MAX_QUOTED_CHARS = 60


def quote_value(value: object, limit: int = MAX_QUOTED_CHARS) -> str:
    """The ``repr`` of ``value`` for an error line, cut to ``limit`` characters.

    A cut value ends with ``...`` and says how long it was:
    ``'aaaaaaaa...' (1048576 characters)``.
    """
    text = repr(value)
    if len(text) <= limit:
        return text
    size = len(value) if isinstance(value, (str, bytes, bytearray, list, tuple, dict)) else len(text)
    unit = "bytes" if isinstance(value, (bytes, bytearray)) else (
        "characters" if isinstance(value, str) else "items" if isinstance(value, (list, tuple, dict)) else "characters")
    return f"{text[: max(limit - 3, 1)]}... ({size} {unit})"


def read_input_bytes(path: str | os.PathLike[str], *, what: str = "file",
                     max_bytes: int = MAX_INPUT_BYTES,
                     error: type[InputError] = InputError) -> bytes:
    """The bytes of the user's input file ``path``, at most ``max_bytes`` of them.

    ``what`` names the kind of file in messages ("scenario", "mission file").  Raises ``error``
    (an :class:`~gcsplan.errors.InputError` subclass) with one line naming the file when it does
    not exist, is a directory, a named pipe or a socket (opening a pipe with no writer would
    block), cannot be read, or holds more than ``max_bytes`` bytes (one bounded read, so a device
    that never ends, such as ``/dev/zero``, is refused too).
    """
    p = Path(path)
    name = os.fspath(path)
    if p.is_dir():
        raise error(f"{name}: is a directory, not a {what}")
    try:
        mode = p.stat().st_mode
    except OSError:
        mode = 0  # missing or unreadable: open() below says which
    if stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode):
        # Opening a FIFO with no writer blocks for ever; a socket cannot be opened.
        raise error(f"{name}: is a {'named pipe' if stat.S_ISFIFO(mode) else 'socket'}, not a {what}")
    try:
        with open(p, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except FileNotFoundError:
        raise error(f"{name}: no such {what}") from None
    except IsADirectoryError:
        raise error(f"{name}: is a directory, not a {what}") from None
    except PermissionError:
        raise error(f"{name}: permission denied reading the {what}") from None
    except OSError as exc:
        raise error(f"{name}: cannot read the {what}: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise error(f"{name}: larger than {max_bytes // (1024 * 1024)} MiB; not a {what} gcsplan reads")
    return data
