"""One BLAS thread while the planner runs: its dense algebra is small, and extra threads only wait.

scipy's L-BFGS-B (the polish, :mod:`gcsplan.planner.polish`) calls BLAS on vectors of a few
hundred entries.  The OpenBLAS that the numpy and scipy wheels bundle hands such calls to its
thread pool, whose threads spin between calls: measured on 2 shared cores, a 10-threat field in
a planning area spends 0.7 s in ``setulb`` with the default pool and 0.06 s with one thread
(plan 0.76 s -> 0.33 s); an 800-variable quadratic takes 0.04-0.12 s against 0.019 s.

:func:`single_blas_thread` sets the bundled OpenBLAS libraries to one thread and restores their
previous count on exit.  The count is process-wide, so other threads that call BLAS meanwhile
run single-threaded too.  Where no bundled OpenBLAS is found (another BLAS, a system build) it
does nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["single_blas_thread"]

# (getter, setter) symbol names of the scipy-openblas builds (32- and 64-bit integer interfaces).
_SYMBOLS = (
    ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
    ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
    ("openblas_get_num_threads", "openblas_set_num_threads"),
)


def _library_dirs() -> list[Path]:
    """The wheels' bundled-library directories (``numpy.libs``, ``scipy.libs``) next to numpy and scipy."""
    import numpy
    import scipy

    out = []
    for mod in (numpy, scipy):
        if mod.__file__ is None:  # not loaded from a file: no wheel directory beside it
            continue
        d = Path(os.path.dirname(mod.__file__)).parent / f"{mod.__name__}.libs"
        if d.is_dir():
            out.append(d)
    return out


@functools.lru_cache(maxsize=1)
def _controls() -> tuple[tuple[Callable[[], int], Callable[[int], None]], ...]:
    """``(get, set)`` of every bundled OpenBLAS found (empty when there is none)."""
    found = []
    for d in _library_dirs():
        for path in sorted(d.glob("libscipy_openblas*.so*")):
            try:
                lib = ctypes.CDLL(str(path))
            except OSError:
                continue
            for get_name, set_name in _SYMBOLS:
                get, put = getattr(lib, get_name, None), getattr(lib, set_name, None)
                if get is not None and put is not None:
                    get.restype, get.argtypes = ctypes.c_int, []
                    put.restype, put.argtypes = None, [ctypes.c_int]
                    found.append((get, put))
                    break
    return tuple(found)


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the body with the bundled OpenBLAS libraries on one thread (module docstring)."""
    controls = _controls()
    previous = [get() for get, _put in controls]
    for _get, put in controls:
        put(1)
    try:
        yield
    finally:
        for (_get, put), n in zip(controls, previous, strict=True):
            put(n)
