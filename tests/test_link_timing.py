"""The retransmission timeout (RFC 6298) that paces download re-requests and upload pushes."""

from __future__ import annotations

import pytest

from gcsplan.link.timing import RetransmitTimer


def test_before_any_round_trip_the_protocol_value_is_used():
    assert RetransmitTimer(initial_s=0.25, floor_s=0.03, ceiling_s=1.5).timeout_s == 0.25


def test_first_and_later_samples_follow_rfc_6298():
    timer = RetransmitTimer(initial_s=0.25, floor_s=0.001, ceiling_s=10.0)
    timer.sample(0.1)  # srtt = R, rttvar = R / 2
    assert timer.timeout_s == pytest.approx(0.1 + 4 * 0.05)
    timer.sample(0.3)  # rttvar = 3/4 rttvar + 1/4 |srtt - R|, then srtt = 7/8 srtt + 1/8 R
    rttvar = 0.75 * 0.05 + 0.25 * abs(0.1 - 0.3)
    srtt = 0.875 * 0.1 + 0.125 * 0.3
    assert (timer.srtt_s, timer.rttvar_s) == (pytest.approx(srtt), pytest.approx(rttvar))
    assert timer.timeout_s == pytest.approx(srtt + 4 * rttvar)


def test_a_steady_fast_link_goes_down_to_the_floor_and_a_slow_radio_raises_it():
    fast = RetransmitTimer(initial_s=0.25, floor_s=0.03, ceiling_s=1.5)
    slow = RetransmitTimer(initial_s=0.25, floor_s=0.03, ceiling_s=1.5)
    for i in range(200):
        fast.sample(0.001)
        slow.sample(0.08 + 0.04 * (i % 2))  # a 57600-baud radio: 80-120 ms round trips
    assert fast.timeout_s == 0.03
    assert 0.12 < slow.timeout_s < 0.25  # above every round trip seen, below the spec's fixed 250 ms


def test_backoff_doubles_up_to_the_ceiling():
    timer = RetransmitTimer(initial_s=0.1, floor_s=0.03, ceiling_s=0.5)
    assert [timer.backoff(k) for k in range(5)] == [0.1, 0.2, 0.4, 0.5, 0.5]
    assert timer.backoff(10_000) == 0.5


def test_bad_samples_are_ignored_and_bad_bounds_refused():
    timer = RetransmitTimer(initial_s=0.25, floor_s=0.03, ceiling_s=1.5)
    timer.sample(float("nan"))
    timer.sample(-1.0)
    assert timer.samples == 0
    with pytest.raises(ValueError, match=r"^RetransmitTimer: floor_s and ceiling_s: expected 0 < floor_s <= ceiling_s"):
        RetransmitTimer(initial_s=0.25, floor_s=0.5, ceiling_s=0.1)
    with pytest.raises(ValueError, match=r"^RetransmitTimer: initial_s: must be a finite number > 0, got 0.0$"):
        RetransmitTimer(initial_s=0.0, floor_s=0.03, ceiling_s=1.5)
