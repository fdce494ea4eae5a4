"""The controller's navigation-quality speed law, without IO: how fast to fly for the autopilot's
own trust in its horizontal position (its EKF_STATUS_REPORT), and the Notices of a change.

Full speed while the EKF's horizontal position is healthy; slower as its test ratio grows; hold
(zero velocity, the goal kept) when the EKF says its horizontal position is no longer usable (its
flags) or the ratio reaches ``hold_ratio``; back on the path once it recovers, with hysteresis.
A vehicle whose autopilot navigates on a DVL (its EKF3 takes position or velocity from external
navigation) holds too while that DVL has no valid bottom track: its EKF keeps a healthy ratio for
seconds after the aiding is gone while its position drifts (measured on ArduSub SITL).
It never changes the mode or arms: an EKF failsafe of the autopilot is the autopilot's override.
The law, its thresholds and what was measured: docs/faults.md, "Navigation quality".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from protocol.messages import Notice

#: MAV's EKF_STATUS_FLAGS (common.xml); written out so that this core needs no MAVLink library
EKF_ATTITUDE = 1
EKF_VELOCITY_HORIZ = 2
EKF_VELOCITY_VERT = 4
EKF_POS_HORIZ_REL = 8
EKF_POS_HORIZ_ABS = 16
EKF_POS_VERT_ABS = 32
EKF_CONST_POS_MODE = 128
EKF_UNINITIALIZED = 1024


class NavQuality(Enum):
    UNKNOWN = "unknown"  # no EKF_STATUS_REPORT (fresh): costs no speed
    GOOD = "good"
    DEGRADED = "degraded"  # slower
    HOLD = "hold"  # zero velocity, the goal kept


@dataclass(frozen=True, slots=True, kw_only=True)
class NavQualitySettings:
    """Thresholds on the EKF's horizontal position test ratio (``pos_horiz_variance``: 0 agrees,
    1 is the EKF's gate). ``slow_ratio``: slowing starts above it (the scale falls linearly from 1
    there to ``min_scale`` just below ``hold_ratio``); ``hold_ratio``: hold (ArduSub's
    ``FS_EKF_THRESH`` default, 0.8, where its own EKF failsafe looks); ``resume_ratio``: a hold ends
    at or below it; ``good_ratio``: "degraded" ends at or below it (the Notices' hysteresis)."""

    slow_ratio: float = 0.5
    hold_ratio: float = 0.8
    resume_ratio: float = 0.5
    good_ratio: float = 0.4
    min_scale: float = 0.3

    def __post_init__(self) -> None:
        for name in ("slow_ratio", "hold_ratio", "resume_ratio", "good_ratio", "min_scale"):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0.0:
                raise ValueError(f"nav {name} must be a finite number >= 0, got {x!r}")
        if not self.good_ratio <= self.slow_ratio < self.hold_ratio:
            raise ValueError(f"nav ratios must satisfy good_ratio <= slow_ratio < hold_ratio, got "
                             f"{self.good_ratio!r}, {self.slow_ratio!r}, {self.hold_ratio!r}")
        if not self.resume_ratio < self.hold_ratio:
            raise ValueError(f"nav resume_ratio must be below hold_ratio, got {self.resume_ratio!r}")
        if not 0.0 < self.min_scale <= 1.0:
            raise ValueError(f"nav min_scale must lie in (0, 1], got {self.min_scale!r}")


def position_usable(flags: int) -> bool:
    """The EKF's flags say it has a horizontal position to navigate on (relative or absolute,
    initialised, not in constant-position mode: no aiding)."""
    return bool(flags & (EKF_POS_HORIZ_REL | EKF_POS_HORIZ_ABS)) and not flags & (
        EKF_CONST_POS_MODE | EKF_UNINITIALIZED)


def next_quality(state: NavQuality, ratio: float | None, usable: bool, s: NavQualitySettings) -> NavQuality:
    """The state after observing ``ratio`` (None: no fresh report) and ``usable`` in ``state``."""
    if ratio is None:
        return NavQuality.UNKNOWN
    if not usable or ratio >= s.hold_ratio:
        return NavQuality.HOLD
    if state is NavQuality.HOLD and ratio > s.resume_ratio:
        return NavQuality.HOLD
    if ratio > s.slow_ratio:
        return NavQuality.DEGRADED
    if state in (NavQuality.DEGRADED, NavQuality.HOLD) and ratio > s.good_ratio:
        return NavQuality.DEGRADED
    return NavQuality.GOOD


def speed_scale(state: NavQuality, ratio: float | None, s: NavQualitySettings) -> float:
    """The factor on the commanded velocity: 0 in a hold, 1 up to ``slow_ratio``, then linearly
    down to ``min_scale`` at ``hold_ratio``."""
    if state is NavQuality.HOLD:
        return 0.0
    if ratio is None or ratio <= s.slow_ratio:
        return 1.0
    f = min(1.0, (ratio - s.slow_ratio) / (s.hold_ratio - s.slow_ratio))
    return 1.0 - (1.0 - s.min_scale) * f


class NavQualityMonitor:
    """The state of :func:`next_quality` over the ticks, and a Notice per change that matters."""

    def __init__(self, settings: NavQualitySettings | None = None) -> None:
        self.s = settings or NavQualitySettings()
        self.state = NavQuality.UNKNOWN
        self.ratio: float | None = None
        self.flags: int | None = None
        self.scale = 1.0
        self.dvl_lost: str | None = None  # why the DVL the autopilot navigates on is not usable

    def update(self, ekf: tuple[int, float] | None, goal_id: str | None = None,
               dvl_lost: str | None = None) -> list[Notice]:
        """Take the latest (flags, horizontal position ratio) of the EKF, or None (no fresh report);
        ``dvl_lost``: why the DVL the autopilot navigates on gives no bottom track (None: it does,
        or the autopilot does not navigate on one), which holds whatever the EKF says."""
        if ekf is not None and not (isinstance(ekf[1], (int, float)) and math.isfinite(ekf[1])):
            ekf = None
        flags, ratio = (None, None) if ekf is None else (int(ekf[0]), float(ekf[1]))
        old, was_dvl = self.state, self.dvl_lost is not None
        if dvl_lost is not None:
            self.state = NavQuality.HOLD
        else:  # out of a DVL hold the EKF decides, with the hold's hysteresis
            self.state = next_quality(old, ratio, flags is not None and position_usable(flags), self.s)
        self.ratio, self.flags = ratio, flags
        self.scale = speed_scale(self.state, ratio, self.s)
        self.dvl_lost = dvl_lost
        if dvl_lost is not None and not was_dvl:
            data = {**self._data(old), "dvl": dvl_lost}
            return [Notice(kind="failsafe", level="error", goal_id=goal_id, data=data,
                           message=f"the autopilot navigates on its DVL, which has {dvl_lost}: holding, "
                                   "the goal kept")]
        if was_dvl and dvl_lost is None and self.state is not NavQuality.HOLD:
            return [Notice(kind="failsafe", level="info", goal_id=goal_id, data=self._data(old),
                           message=f"DVL bottom track back: on at speed x{self.scale:.2f}")]
        if self.state is old or (was_dvl and dvl_lost is None):
            return []
        return self._notices(old, goal_id)

    def details(self) -> dict[str, object]:
        """For the controller's Status (``details.nav_quality``)."""
        return {"state": self.state.value, "scale": round(self.scale, 3),
                "pos_horiz_ratio": None if self.ratio is None else round(self.ratio, 4),
                "flags": self.flags, "slow_ratio": self.s.slow_ratio, "hold_ratio": self.s.hold_ratio,
                "resume_ratio": self.s.resume_ratio, "dvl_lost": self.dvl_lost}

    def _data(self, old: NavQuality) -> dict[str, object]:
        return {"nav_quality": self.state.value, "previous": old.value, "pos_horiz_ratio": self.ratio,
                "flags": self.flags, "scale": round(self.scale, 3)}

    def _notices(self, old: NavQuality, goal_id: str | None) -> list[Notice]:
        new = self.state
        data = self._data(old)
        r = "no report" if self.ratio is None else f"horizontal position ratio {self.ratio:.2f}"
        if new is NavQuality.HOLD:
            why = "its flags say no usable horizontal position" if (
                self.flags is not None and not position_usable(self.flags)) else r
            return [Notice(kind="failsafe", level="error", goal_id=goal_id, data=data,
                           message=f"navigation not usable ({why}): holding, the goal kept")]
        if new is NavQuality.DEGRADED and old is not NavQuality.HOLD:
            return [Notice(kind="warning", level="warning", goal_id=goal_id, data=data,
                           message=f"navigation degraded ({r}): speed x{self.scale:.2f}")]
        if new is NavQuality.DEGRADED:  # out of a hold, still slowed
            return [Notice(kind="failsafe", level="info", goal_id=goal_id, data=data,
                           message=f"navigation usable again ({r}): on at speed x{self.scale:.2f}")]
        if new is NavQuality.GOOD and old in (NavQuality.DEGRADED, NavQuality.HOLD):
            return [Notice(kind="failsafe", level="info", goal_id=goal_id, data=data,
                           message=f"navigation good again ({r}): full speed")]
        if new is NavQuality.UNKNOWN and old in (NavQuality.DEGRADED, NavQuality.HOLD):
            return [Notice(kind="warning", level="warning", goal_id=goal_id, data=data,
                           message="EKF status no longer reported: flying at full speed")]
        return []
