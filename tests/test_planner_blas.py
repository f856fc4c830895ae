"""The planner's one-BLAS-thread scope (gcsplan.planner._blas): set inside, restored after, even on errors."""

from __future__ import annotations

import pytest

from gcsplan.planner._blas import _controls, single_blas_thread


def counts():
    return [get() for get, _put in _controls()]


def test_inside_the_scope_every_bundled_openblas_runs_one_thread_and_the_count_comes_back():
    before = counts()
    with single_blas_thread():
        assert all(n == 1 for n in counts())
    assert counts() == before


def test_the_count_comes_back_when_the_body_raises():
    before = counts()
    with pytest.raises(RuntimeError), single_blas_thread():
        raise RuntimeError("planner failed")
    assert counts() == before


def test_the_wheels_openblas_is_found_here():
    # numpy's and scipy's wheels each bundle a scipy-openblas; without them the scope does nothing.
    import numpy

    if "scipy-openblas" not in str(numpy.show_config(mode="dicts").get("Build Dependencies", {}).get("blas", {})):
        pytest.skip("numpy is not built against the bundled scipy-openblas")
    assert len(_controls()) >= 1
