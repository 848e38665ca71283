"""Protocols as data: belt schedules built from phases in people's units.

A protocol is a list of phases, each a duration (seconds or minutes) at two
belt speeds, joined by linear ramps of ``ramp_s`` seconds (the release's
``transitionTime``). Speeds are given non-dimensionally (as the release
writes them, belt 1 first, negative) or in m/s (``speeds_in="m/s"``).
"""

from typing import NamedTuple, Sequence

import numpy as np

from . import constants as C
from .schedule import BeltSchedule, make_schedule


class Phase(NamedTuple):
    """A phase of constant belt speeds.

    Attributes:
      seconds: duration (s, > 0).
      v1, v2: belt speeds (non-dimensional, or m/s per the protocol).
      label: name of the phase (e.g. "baseline", "adaptation").
    """

    seconds: float
    v1: float
    v2: float
    label: str = ""


def minutes(m: float) -> float:
    """Seconds in ``m`` minutes."""
    return 60.0 * m


class Protocol(NamedTuple):
    """Phases joined by ramps.

    Attributes:
      phases: the phases in order.
      ramp_s: duration of each ramp between phases (s, >= 0).
      leg_length: leg length for non-dimensionalisation (m).
      speeds_in: "nondim" or "m/s".
    """

    phases: Sequence[Phase]
    ramp_s: float = 10.0
    leg_length: float = C.LEG_LENGTH
    speeds_in: str = "nondim"

    def knots(self) -> np.ndarray:
        """(K, 3) rows ``[t, v1, v2]``, non-dimensional."""
        if not self.phases:
            raise ValueError("protocol: needs at least one phase")
        if self.ramp_s < 0:
            raise ValueError(f"protocol ramp_s={self.ramp_s}: must be >= 0")
        if self.speeds_in not in ("nondim", "m/s"):
            raise ValueError(f"protocol speeds_in={self.speeds_in!r}: 'nondim' or 'm/s'")
        tu = C.time_unit(self.leg_length)
        su = C.speed_unit(self.leg_length) if self.speeds_in == "m/s" else 1.0
        rows, t = [], 0.0
        for j, ph in enumerate(self.phases):
            if not ph.seconds > 0:
                raise ValueError(f"protocol phase {j} seconds={ph.seconds}: must be > 0")
            if j > 0:
                t += self.ramp_s
            rows.append([t / tu, ph.v1 / su, ph.v2 / su])
            t += ph.seconds
            rows.append([t / tu, ph.v1 / su, ph.v2 / su])
        return np.asarray(rows)

    def schedule(self) -> BeltSchedule:
        return make_schedule(self.knots())

    def phase_bounds(self) -> list:
        """``[(label, t_start, t_end)]`` of each phase, non-dimensional."""
        k = self.knots()
        return [(ph.label, k[2 * j, 0], k[2 * j + 1, 0]) for j, ph in enumerate(self.phases)]

    def duration(self) -> float:
        """Total duration, non-dimensional."""
        return float(self.knots()[-1, 0])


TIED = -0.375
FAST, SLOW = -0.5, -0.25

#: Classic split belt (paper Fig. 2a): 9 + 0.83 min tied, 30 min split, 30 min tied.
CLASSIC_SPLIT_BELT = Protocol([
    Phase(minutes(9), TIED, TIED, "baseline"),
    Phase(50.0, TIED, TIED, "baseline"),
    Phase(minutes(29 + 50 / 60), FAST, SLOW, "adaptation"),
    Phase(minutes(29 + 50 / 60), TIED, TIED, "post-adaptation"),
])


def phase_labels(protocol: Protocol, t) -> np.ndarray:
    """Label of the phase (or "ramp") at each non-dimensional time in ``t``."""
    t = np.asarray(t)
    out = np.full(t.shape, "ramp", dtype=object)
    for label, a, b in protocol.phase_bounds():
        out[(t >= a) & (t <= b)] = label
    return out
