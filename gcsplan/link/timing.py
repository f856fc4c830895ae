"""How long to wait for a vehicle's reply: a retransmission timeout from measured round trips.

The estimator is the one TCP uses (RFC 6298, "Computing TCP's Retransmission Timer"): a
smoothed round trip ``srtt`` and its mean deviation ``rttvar``, updated from each clean
round trip (Karn's rule: a reply to a message that was sent more than once gives no
sample, it cannot be told which copy it answers), and a timeout ``srtt + 4 * rttvar``
kept within a floor and a ceiling.  Each further wait for the same reply doubles the
timeout (exponential back-off), up to the ceiling.

Why it matters for missions: on a lossy link most of a transfer's time is spent waiting
for replies that were lost.  A fixed 250 ms wait costs 250 ms per loss; a timeout that
follows the link costs a few round trips (about 1 ms to MAVSDK's server on loopback, one
50 Hz loop tick of 20 ms to ArduPilot) and still waits long enough on a 57600-baud radio,
whose round trips of 50-100 ms raise the estimate.

Units: seconds throughout.
"""

from __future__ import annotations

import math

__all__ = ["RetransmitTimer"]

_ALPHA = 1.0 / 8.0  # RFC 6298's gains and deviation factor
_BETA = 1.0 / 4.0
_K = 4.0


class RetransmitTimer:
    """An RFC 6298 retransmission timeout, in seconds, within ``[floor_s, ceiling_s]``.

    ``initial_s``: the timeout until the first round trip is measured (the protocol's own
    value, e.g. 0.25 s for a mission item).  :meth:`sample` adds a clean round trip,
    :attr:`timeout_s` is the current timeout and :meth:`backoff` the wait after ``tries``
    unanswered sends.
    """

    __slots__ = ("ceiling_s", "floor_s", "initial_s", "rttvar_s", "samples", "srtt_s")

    def __init__(self, *, initial_s: float, floor_s: float, ceiling_s: float) -> None:
        if not 0.0 < floor_s <= ceiling_s or not math.isfinite(ceiling_s):
            raise ValueError(f"RetransmitTimer: floor_s and ceiling_s: expected 0 < floor_s <= ceiling_s < inf, "
                             f"got {floor_s!r} and {ceiling_s!r}")
        if not initial_s > 0.0 or not math.isfinite(initial_s):
            raise ValueError(f"RetransmitTimer: initial_s: must be a finite number > 0, got {initial_s!r}")
        self.initial_s = float(initial_s)
        self.floor_s = float(floor_s)
        self.ceiling_s = float(ceiling_s)
        self.srtt_s = math.nan
        self.rttvar_s = math.nan
        self.samples = 0

    def sample(self, round_trip_s: float) -> None:
        """Add one clean round trip (seconds; negative or non-finite values are ignored)."""
        if not (round_trip_s >= 0.0 and math.isfinite(round_trip_s)):
            return
        if self.samples == 0:
            self.srtt_s = round_trip_s
            self.rttvar_s = round_trip_s / 2.0
        else:
            self.rttvar_s = (1.0 - _BETA) * self.rttvar_s + _BETA * abs(self.srtt_s - round_trip_s)
            self.srtt_s = (1.0 - _ALPHA) * self.srtt_s + _ALPHA * round_trip_s
        self.samples += 1

    @property
    def timeout_s(self) -> float:
        """``srtt + 4 * rttvar`` within the floor and the ceiling; ``initial_s`` before any sample."""
        if self.samples == 0:
            return min(self.ceiling_s, max(self.floor_s, self.initial_s))
        return min(self.ceiling_s, max(self.floor_s, self.srtt_s + _K * self.rttvar_s))

    def backoff(self, tries: int) -> float:
        """The wait after ``tries`` (>= 0) unanswered sends of the same message: the timeout doubled each time, at most the ceiling."""
        return min(self.ceiling_s, self.timeout_s * 2.0 ** min(max(tries, 0), 30))
