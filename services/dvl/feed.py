"""What the DVL client tells the autopilot, pure (standard library and protocol.dvl; no clock, no
IO): ArduSub's EKF3 takes a DVL as external navigation, as Blue Robotics' BlueOS DVL extension feeds
it: per valid bottom-track report one VISION_POSITION_DELTA (time delta, attitude delta since the
previous report, position delta = velocity x time delta in the body frame, confidence from the
figure of merit) and one DISTANCE_SENSOR (the altitude, downward). Another component feeding the
same messages is detected and refused: two feeders must never run at once. docs/dvl.md, "Feeding
the autopilot"; the MAVLink builders are protocol.mavlink.companion's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from protocol import dvl as wl

#: [m/s] a figure of merit of this or worse is confidence 0 (BlueOS's scale: 0 is perfect)
FOM_MAX = 0.4
MIN_DISTANCE_CM = 5  # the A50's 0.05 m
MAX_DISTANCE_CM = 5000  # its 50 m
MAX_DT = 1.0  # [s] a longer gap between reports is no delta (the first after a gap is skipped)


class PositionDelta(NamedTuple):
    """VISION_POSITION_DELTA's fields: ``time_delta_usec`` [us], ``angle_delta`` (roll, pitch,
    yaw) [rad], ``position_delta`` (forward, right, down) [m], ``confidence`` [%]."""

    time_delta_usec: int
    angle_delta: tuple[float, float, float]
    position_delta: tuple[float, float, float]
    confidence: float


def confidence(fom: float) -> float:
    """[%] 100 for a perfect velocity, 0 at :data:`FOM_MAX` [m/s] and worse."""
    return 100.0 * (1.0 - min(FOM_MAX, max(0.0, fom)) / FOM_MAX)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(slots=True)
class Feeder:
    """Turns reports into autopilot messages; :meth:`attitude` takes the vehicle's attitude
    (ATTITUDE, [rad]) as it comes. ``refused`` once another feeder was seen: then nothing more
    is fed (:meth:`other_feeder`)."""

    own_system: int
    own_component: int
    #: [rad] the autopilot's heading error (its heading minus the true one, clockwise positive): each
    #: displacement is turned back by it, so the EKF's rotation by its own heading puts it where the
    #: vehicle went (docs/dvl.md, "Heading alignment"); 0: fed as measured
    heading_offset: float = 0.0
    last_attitude: tuple[float, float, float] | None = None  # at the previous fed report
    now_attitude: tuple[float, float, float] | None = None
    refused: str | None = None  # why feeding stopped
    fed: int = 0
    skipped: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.heading_offset, (int, float)) and math.isfinite(self.heading_offset)
                and abs(self.heading_offset) <= math.pi / 6):
            raise ValueError("heading_offset must be a finite angle within 30 deg [rad], "
                             f"got {self.heading_offset!r}")

    def attitude(self, roll: float, pitch: float, yaw: float) -> None:
        if all(math.isfinite(x) for x in (roll, pitch, yaw)):
            self.now_attitude = (roll, pitch, yaw)

    def delta(self, r: wl.VelocityReport) -> PositionDelta | None:
        """The VISION_POSITION_DELTA of report ``r``, or None: not bottom-tracking, not valid, no
        time delta (the first report, or after a gap of more than :data:`MAX_DT`), or refused."""
        dt = r.time / 1000.0
        if self.refused is not None or r.tracking_mode != "bottom" or not r.velocity_valid:
            self.skipped += 1
            return None
        att, self.last_attitude = self.last_attitude, self.now_attitude
        if not 0.0 < dt <= MAX_DT:
            self.skipped += 1
            return None
        d_att = (0.0, 0.0, 0.0)
        if att is not None and self.now_attitude is not None:
            d_att = (_wrap(self.now_attitude[0] - att[0]), _wrap(self.now_attitude[1] - att[1]),
                     _wrap(self.now_attitude[2] - att[2]))
        self.fed += 1
        f, rt = r.vx * dt, r.vy * dt
        if self.heading_offset:
            c, s = math.cos(self.heading_offset), math.sin(self.heading_offset)
            f, rt = f * c + rt * s, rt * c - f * s
        move = (f, rt, r.vz * dt)
        return PositionDelta(int(round(dt * 1e6)), d_att, move, confidence(r.fom))

    def distance_cm(self, r: wl.VelocityReport) -> int | None:
        """DISTANCE_SENSOR's current_distance [cm] of ``r``, or None without a valid altitude."""
        if self.refused is not None or not r.velocity_valid or r.tracking_mode != "bottom":
            return None
        cm = int(round(r.altitude * 100.0))
        return cm if MIN_DISTANCE_CM <= cm <= MAX_DISTANCE_CM else None

    def other_feeder(self, system: int, component: int, kind: str) -> str | None:
        """A ``kind`` (VISION_POSITION_DELTA, ...) seen from ``system``/``component``: when it is
        not this client, feeding stops for good; returns the reason once (None otherwise)."""
        if (system, component) == (self.own_system, self.own_component) or self.refused is not None:
            return None
        self.refused = (f"another component (system {system}, component {component}) already sends "
                        f"{kind} to the autopilot (BlueOS's DVL extension?): not feeding it; stop the "
                        "other feeder or run with [dvl] feed_autopilot = false")
        return self.refused
