"""Pure readers of the optional vehicle telemetry the controller forwards in NavState.

* ``SERVO_OUTPUT_RAW`` -> ``NavState.motor_pwm``: servo1_raw.. [us] (servo9..16 when the
  MAVLink 2 extension is present), trailing unused (0) outputs dropped;
* ``DEBUG_VECT`` named ``DVL_WATER`` -> ``NavState.dvl_water_velocity``: the DVL's water track,
  read by :func:`protocol.mavlink.parse_dvl_water_track` (the one reader of that message: x/y/z
  the body-frame velocity through the water [m/s], x forward, y right, z down), rotated to local
  NED by the attitude at its arrival (:func:`protocol.frames.body_to_ned`); the vehicle sends it
  only while the DVL has water lock, so the controller forwards it only while it is at most
  :data:`DVL_MAX_AGE` old.

No IO, no clock: times are arguments.
"""

from __future__ import annotations

import math
from typing import Any

from protocol import mavlink as ml
from protocol.frames import body_to_ned

DVL_MAX_AGE = 0.5  # [s]
MAX_SERVOS = 16


def servo_pwm(msg: Any) -> tuple[int, ...] | None:
    """The PWM outputs [us] of a SERVO_OUTPUT_RAW, servo1 first, trailing zeros dropped;
    None when no output is in use or a value is not an integer in [0, 65535]."""
    vals: list[int] = []
    for i in range(1, MAX_SERVOS + 1):
        x = getattr(msg, f"servo{i}_raw", None)
        if x is None:
            break
        if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= 65535:
            return None
        vals.append(x)
    while vals and vals[-1] == 0:
        vals.pop()
    return tuple(vals) if vals else None


def dvl_water_ned(msg: Any, attitude: tuple[float, float, float]) -> tuple[float, float, float] | None:
    """The NED water velocity [m/s] of a DEBUG_VECT named ``DVL_WATER`` at ``attitude`` (roll,
    pitch, yaw [rad]); None for another DEBUG_VECT or non-finite values."""
    try:
        v = ml.parse_dvl_water_track(msg)
    except (ml.MavlinkError, AttributeError, TypeError, ValueError):  # not finite, or not a message
        return None
    if v is None or not all(math.isfinite(c) for c in attitude):
        return None
    return body_to_ned(v, *attitude)


def fresh(value: Any, received: float, now: float, max_age: float = DVL_MAX_AGE) -> Any:
    """``value`` if it was received at most ``max_age`` [s] before ``now``, else None."""
    return value if value is not None and now - received <= max_age else None
