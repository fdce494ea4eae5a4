"""ArduPilot SITL's JSON physics protocol and the lock-stepped vehicle behind it. Pure: numpy and the
standard library, no clock, no IO (the UDP socket and the bus are :mod:`sim.json_physics`).
docs/ardusub.md, "The physics backend", explains the whole.

Protocol (ArduPilot ``libraries/SITL/SIM_JSON.cpp``, ``examples/JSON/readme.md``): SITL sends one
binary servo packet per physics frame, little-endian ``uint16 magic 18458, uint16 frame_rate [Hz],
uint32 frame_count, 16 x uint16 pwm [us]`` (40 bytes; magic 29569 with 32 PWMs, 72 bytes); the
physics answers each with one line of **compact** JSON (SITL's parser takes ``"key":[a,b,c]``, no
spaces), preceded and followed by ``\\n``: ``timestamp`` [s] (SITL's clock follows it),
``imu.gyro`` [rad/s] and ``imu.accel_body`` [m/s^2] (body FRD, the specific force), ``position``
[m] and ``velocity`` [m/s] NED, ``quaternion`` (w, x, y, z) body to NED. A packet whose
``frame_count`` equals the last one is a re-send (SITL got no answer within a second): the same
answer goes back, the body does not step. A smaller ``frame_count`` is a restarted SITL: the body
starts again.

:class:`FdmCore` steps :mod:`sim.rigid_body` by ``1 / frame_rate`` per frame in the scenario's
current (``current_at(p, t)``; held off until :meth:`FdmCore.engage`, as the SIM_WIND path does:
a disarmed vehicle must not drift before its EKF sets its origin) and against its obstacle map:
a step that enters an obstacle cell (or whose hull comes to overlap one: the scenario's ``[vehicle]
radius``) stops the body at the contact (:meth:`ObstacleMap.trace`, as :mod:`sim.world` does) and
starts a collision when it was not in contact.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field, replace

import numpy as np

from sim import rigid_body as rb
from sim.currents import CurrentField
from sim.physics import ObstacleMap

MAGIC_16 = 18458
MAGIC_32 = 29569
_HEAD = struct.Struct("<HHI")
_PWM16 = struct.Struct("<16H")
_PWM32 = struct.Struct("<32H")
SIZE_16 = _HEAD.size + _PWM16.size  # 40 bytes
SIZE_32 = _HEAD.size + _PWM32.size  # 72 bytes
#: frame rates [Hz] accepted from SITL (SIM_RATE_HZ; outside: the packet is refused)
RATE_RANGE = (20.0, 2000.0)


class FrameError(ValueError):
    """A servo packet that is not SITL's; the message says why."""


@dataclass(frozen=True, slots=True)
class ServoFrame:
    frame_rate: int  # [Hz]
    frame_count: int
    pwm: tuple[int, ...]  # [us] servo 1..16 (or 32)


def decode_servo(data: bytes) -> ServoFrame:
    """One SITL servo packet; :class:`FrameError` for anything else."""
    if len(data) < _HEAD.size:
        raise FrameError(f"servo packet of {len(data)} bytes, shorter than its {_HEAD.size}-byte header")
    magic, rate, count = _HEAD.unpack_from(data)
    if magic == MAGIC_16 and len(data) == SIZE_16:
        pwm = _PWM16.unpack_from(data, _HEAD.size)
    elif magic == MAGIC_32 and len(data) == SIZE_32:
        pwm = _PWM32.unpack_from(data, _HEAD.size)
    else:
        raise FrameError(f"servo packet with magic {magic} and {len(data)} bytes; SITL sends magic "
                         f"{MAGIC_16} with {SIZE_16} bytes or {MAGIC_32} with {SIZE_32}")
    if not RATE_RANGE[0] <= rate <= RATE_RANGE[1]:
        raise FrameError(f"servo packet frame rate {rate} Hz outside [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}]")
    return ServoFrame(frame_rate=rate, frame_count=count, pwm=tuple(pwm))


def encode_servo(frame: ServoFrame) -> bytes:
    """The packet SITL would send (for tests and benchmarks)."""
    pwm = tuple(frame.pwm) + (0,) * (16 - len(frame.pwm)) if len(frame.pwm) <= 16 else tuple(frame.pwm)
    if len(pwm) == 16:
        return _HEAD.pack(MAGIC_16, frame.frame_rate, frame.frame_count) + _PWM16.pack(*pwm)
    return _HEAD.pack(MAGIC_32, frame.frame_rate, frame.frame_count) + _PWM32.pack(*pwm)


_STATE = ('\n{"timestamp":%.9f,"imu":{"gyro":[%.6f,%.6f,%.6f],"accel_body":[%.6f,%.6f,%.6f]},'
          '"position":[%.6f,%.6f,%.6f],"velocity":[%.6f,%.6f,%.6f],"quaternion":[%.9f,%.9f,%.9f,%.9f]}\n')


def encode_state(s: rb.RigidState) -> bytes:
    """The JSON answer to SITL for state ``s``: compact (what ``json.dumps(..., separators=(',',
    ':'))`` writes, formatted directly: five times faster), one line between newlines; ValueError
    for a state that is not finite (it would not be JSON)."""
    values = (s.t, *s.omega, *s.accel_body, *s.position, *s.velocity, *s.q)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"state is not finite: {s!r}")
    return (_STATE % values).encode()


@dataclass(frozen=True, slots=True)
class TruthSample:
    """Position [m], velocity over ground [m/s], the current [m/s], water-relative velocity [m/s],
    sim time [s], in contact now, collisions so far."""

    position: tuple[float, ...]
    velocity: tuple[float, ...]
    current: tuple[float, ...]
    water_velocity: tuple[float, ...]
    sim_time: float
    collided: bool
    collisions: int


@dataclass
class FdmCore:
    """The vehicle SITL flies: one :mod:`sim.rigid_body` body, the current, the map.

    ``start``: the body's start NED [m] (a 2D map: its x, y; the body floats at the surface).
    ``ndim``: the map's dimension (2: collisions in x, y). ``current_origin``: where the local 0
    lies in the current field's frame (the original scenario's: its start), ``ndim`` numbers.
    """

    body: rb.Body
    current: CurrentField
    grid: ObstacleMap
    ndim: int
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    current_origin: tuple[float, ...] = ()
    state: rb.RigidState = field(init=False)
    last_count: int | None = None
    last_reply: bytes = b""
    engaged: bool = False  # the current and a tether act (latched by engage())
    idle: rb.Body = field(init=False)  # the body before engage(): no tether
    in_contact: bool = False
    collisions: int = 0
    steps: int = 0
    resends: int = 0
    resets: int = 0

    def __post_init__(self) -> None:
        if self.ndim not in (2, 3):
            raise ValueError(f"ndim must be 2 or 3, got {self.ndim}")
        if not self.current_origin:
            self.current_origin = (0.0,) * self.ndim
        if len(self.current_origin) != self.ndim:
            raise ValueError(f"current_origin needs {self.ndim} numbers, got {self.current_origin!r}")
        self.state = rb.initial_state(self.body, self.start)
        self.idle = replace(self.body, hydro=replace(self.body.hydro, tether_pull=0.0, tether_drag=0.0))

    def engage(self) -> None:
        """The vehicle flies (armed in GUIDED): the current and a tether act from now on (before, the
        vehicle sits at the surface while its EKF sets its origin; pulled by a tether it would drift
        from the origin the map was placed at, as the emulator's vehicle, pinned until engaged, does not)."""
        self.engaged = True

    def current_ned(self) -> tuple[float, float, float]:
        """The current [m/s] NED at the body now (0 until engaged)."""
        if not self.engaged:
            return (0.0, 0.0, 0.0)
        p = self.state.position
        at = np.asarray(p[: self.ndim]) + np.asarray(self.current_origin)
        c = np.asarray(self.current.current_at(at, self.state.t), dtype=float)
        if c.shape[0] == 2:
            return (float(c[0]), float(c[1]), 0.0)
        return (float(c[0]), float(c[1]), float(c[2]))

    def on_frame(self, frame: ServoFrame) -> tuple[bytes, bool]:
        """Step for one servo frame; (the JSON answer, True if a collision started)."""
        if self.last_count is not None and frame.frame_count == self.last_count:
            self.resends += 1
            return self.last_reply, False
        if self.last_count is not None and frame.frame_count < self.last_count:
            self.resets += 1  # SITL restarted: so does the body
            self.state = rb.initial_state(self.body, self.start)
            self.in_contact = False
        self.last_count = frame.frame_count
        started = self._step(1.0 / frame.frame_rate, frame.pwm)
        self.steps += 1
        self.last_reply = encode_state(self.state)
        return self.last_reply, started

    def _step(self, dt: float, pwm: tuple[int, ...]) -> bool:
        s0 = self.state
        s1 = rb.step(self.body if self.engaged else self.idle, s0, dt, pwm[:6], self.current_ned())
        n = self.ndim
        p0, p1 = s0.position, s1.position
        hit = False
        if p0[:n] != p1[:n]:
            cell1 = self._cell(p1)
            if self.grid.radius > 0.0 or cell1 != self._cell(p0) or self.grid.blocked(cell1):
                hit, stop = self.grid.trace(np.asarray(p0[:n]), np.asarray(p1[:n]))
                if hit:
                    pos = [float(x) for x in stop] + list(p1[n:])
                    s1 = rb.stopped(s1, (pos[0], pos[1], pos[2]))
        started = hit and not self.in_contact
        if started:
            self.collisions += 1
        self.in_contact = hit
        self.state = s1
        return started

    def _cell(self, p: tuple[float, ...]) -> tuple[int, ...]:
        """:meth:`ObstacleMap.cell_of` in plain floats (it runs twice a frame)."""
        g = self.grid
        return tuple(math.floor((p[a] - float(g.origin[a])) / g.cell_size + 0.5) for a in range(self.ndim))

    def truth(self) -> TruthSample:
        """The truth now, in the map's ``ndim`` components."""
        n = self.ndim
        s = self.state
        c = self.current_ned()
        return TruthSample(position=s.position[:n], velocity=s.velocity[:n], current=c[:n],
                           water_velocity=tuple(v - w for v, w in zip(s.velocity[:n], c[:n], strict=True)),
                           sim_time=s.t, collided=self.in_contact, collisions=self.collisions)

    def blocked_start(self) -> bool:
        return not self.grid.free_at(np.asarray(self.start[: self.ndim]))
