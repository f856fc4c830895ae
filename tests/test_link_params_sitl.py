"""Reading ArduPlane's parameters and limits from the real ArduPlane SITL.

Runs when ``GCSPLAN_SITL_BINARY`` names an ArduPlane SITL executable, or when
``../shared/sitl/arduplane`` exists; skipped otherwise, with the reason.  Two SITLs run for
the module, started together on loopback with wiped EEPROMs: one with ArduPilot's
``plane.parm`` as ``--defaults`` (what the values read must equal, from the file itself), one
without (its firmware defaults, which :data:`gcsplan.autopilot_limits.ARDUPLANE_DEFAULTS` must
equal).  Each test opens and closes its own link.
"""

from __future__ import annotations

import math
import os
import struct
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from gcsplan.autopilot_limits import (
    ARDUPLANE_DEFAULTS,
    fetch_autopilot_limits,
    limits_from_parm_file,
    parameter_names,
    read_parm_file,
)
from gcsplan.link import LinkOptions, open_connection
from gcsplan.link.params import read_parameters
from gcsplan.link.sitl import SitlHome, SitlProcess

_SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "sitl"
BINARY = os.environ.get("GCSPLAN_SITL_BINARY") or (str(_SHARED / "arduplane") if (_SHARED / "arduplane").is_file()
                                                   else None)
PLANE_PARM = Path(os.environ.get("GCSPLAN_SITL_DEFAULTS") or _SHARED / "plane.parm")
pytestmark = pytest.mark.skipif(
    BINARY is None or "plane" not in Path(BINARY).name or not PLANE_PARM.is_file(),
    reason="needs an ArduPlane SITL: GCSPLAN_SITL_BINARY is not set (or not arduplane) and ../shared/sitl/arduplane "
           "with its plane.parm is not there")

OPTIONS = LinkOptions(heartbeat_timeout_s=60.0)
HOME = SitlHome(lat_deg=-35.363261, lon_deg=149.165230, amsl_m=584.0, heading_deg=353.0)


@pytest.fixture(scope="module")
def sitls(tmp_path_factory) -> Iterator[tuple[SitlProcess, SitlProcess]]:
    if BINARY is None:
        pytest.skip("GCSPLAN_SITL_BINARY is not set")
    with SitlProcess(BINARY, tmp_path_factory.mktemp("sitl-parm"), home=HOME, defaults=PLANE_PARM) as tuned, \
            SitlProcess(BINARY, tmp_path_factory.mktemp("sitl-bare"), home=HOME) as bare:
        yield tuned, bare


@pytest.fixture
def tuned(sitls):
    return sitls[0]


@pytest.fixture
def bare(sitls):
    return sitls[1]


def test_values_read_over_udp_are_plane_parms(tuned):
    in_file = read_parm_file(PLANE_PARM)
    names = parameter_names()
    with open_connection(tuned.url, OPTIONS) as link:
        started = time.monotonic()
        got = read_parameters(link, names)
        elapsed_s = time.monotonic() - started
    assert list(got) == list(names)  # ArduPlane V4.7 has every current name
    assert got["WP_RADIUS"] == 50.0 and got["AIRSPEED_CRUISE"] == 22.0 and got["ROLL_LIMIT_DEG"] == 65.0
    set_by_file = {n: v for n, v in in_file.items() if n in got}
    assert len(set_by_file) == 7
    assert {n: got[n] for n in set_by_file} == set_by_file
    # What plane.parm leaves alone is the firmware default.
    assert {n: v for n, v in got.items() if n not in set_by_file} == {
        n: v for n, v in ARDUPLANE_DEFAULTS.items() if n not in set_by_file}
    # One request each, 16 names, a window of 10: no retry was needed, so well inside one timeout per window.
    assert elapsed_s < 2 * 1.0, f"reading {len(names)} parameters took {elapsed_s:.2f} s"
    print(f"\nread {len(names)} parameters over UDP from ArduPlane SITL in {elapsed_s:.3f} s")


def test_every_value_of_plane_parm_even_when_requests_overflow_the_vehicle_queue(tuned):
    # 80 requests at once: ArduPilot queues about 20 and drops the rest, which are repeated after timeout_s.
    in_file = read_parm_file(PLANE_PARM)
    with open_connection(tuned.url, OPTIONS) as link:
        got = read_parameters(link, list(in_file), window=len(in_file), timeout_s=0.5)
    assert len(in_file) == 80
    assert got == {name: _float32(value) for name, value in in_file.items()}


def _float32(value: float) -> float:
    """``value`` as the float32 that PARAM_VALUE carries."""
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def test_the_defaults_table_is_the_firmwares(bare):
    with open_connection(bare.url, OPTIONS) as link:
        got = read_parameters(link, parameter_names())
    assert got == dict(ARDUPLANE_DEFAULTS)


def test_an_unknown_or_old_name_is_absent(tuned):
    with open_connection(tuned.url, OPTIONS) as link:
        started = time.monotonic()
        got = read_parameters(link, ["LIM_ROLL_CD", "TRIM_ARSPD_CM", "NO_SUCH_PARAM", "WP_RADIUS"], timeout_s=0.4,
                              retries=1)
        elapsed_s = time.monotonic() - started
    assert got == {"WP_RADIUS": 50.0}
    assert 0.8 <= elapsed_s < 0.8 + 1.0  # (retries + 1) timeouts for the names nobody answers, and not much more


def test_integer_parameters_are_decoded(tuned):
    # AIRSPEED_MIN is INT16 and TECS_PITCH_MAX INT8 on ArduPlane; C-cast floats.
    with open_connection(tuned.url, OPTIONS) as link:
        got = read_parameters(link, ["AIRSPEED_MIN", "TECS_PITCH_MAX", "LOG_BITMASK", "ARSPD_USE"])
    assert got == {"AIRSPEED_MIN": 10.0, "TECS_PITCH_MAX": 15.0, "LOG_BITMASK": 65535.0, "ARSPD_USE": 1.0}


def test_fetch_equals_the_file(tuned):
    limits = fetch_autopilot_limits(tuned.url, options=OPTIONS)
    from_file = limits_from_parm_file(PLANE_PARM)
    assert limits.source == tuned.url and limits.assumed == ()
    for name in limits.__dataclass_fields__:
        if name not in ("source", "assumed"):
            assert getattr(limits, name) == getattr(from_file, name), name
    assert math.isclose(limits.turn_radius_m(22.0), 22.0**2 / (9.80665 * math.tan(math.radians(65.0))))
