"""The vehicle's velocity through the water from its motor outputs (pure: numpy + stdlib).

The current estimator needs ``v_water`` (services/estimator/filter.py: ``z = v_ground - v_water``).
On ArduSub the setpoint is an *over-ground* velocity, so the commanded velocity says nothing about
the water; the thrust does. In steady motion the thrusters' force balances the hydrodynamic drag on
the water-relative velocity, so inverting the drag gives ``v_water``:

1. PWM -> thrust per thruster (SIM_Submarine::calculate_forces): a PWM strictly inside ``valid``
   and outside the inclusive ESC ``deadzone`` gives ``o = (pwm - neutral) / range`` and
   ``T = o |o| * max`` [N]; otherwise 0;
2. thrust -> body force through the frame's mixing (AP_Motors6DOF, SUB_FRAME_VECTORED): thruster
   ``i`` with factors ``(roll, pitch, yaw, throttle, forward, lateral)`` pushes along
   ``(forward, lateral, -throttle)`` (body forward, right, down), ``F = sum_i T_i d_i`` [N];
3. drag balance per body axis (SIM_Submarine::calculate_drag_force, ``F_D = rho A Cd / 2 u|u|``):
   ``F - bias = k u |u|`` so ``u = sign(F - bias) sqrt(|F - bias| / k)`` [m/s]; ``bias`` [N] is the
   force that holds the vehicle at rest (buoyancy and trim; vertical only on SITL);
4. body -> NED by the attitude (ZYX Euler roll, pitch, yaw [rad], ATTITUDE):
   ``v_water = Rz(yaw) Ry(pitch) Rx(roll) u``.

It is a steady-state model: while the vehicle accelerates, ``weight * a`` of the thrust is not
drag, and inside the deadzone (about 0.13 m/s forward on SITL) it sees no water velocity at all.
:func:`inputs_from_outputs` inverts the mixing itself (motor outputs -> ArduSub's roll, pitch, yaw,
throttle, forward and lateral inputs, least squares).

Vehicle model file (TOML), as written by ``python -m services.estimator.calibrate``::

    name = "ArduSub vectored (calibrated)"
    frame = "vectored"

    [thrust]                   # one thruster, SIM_Submarine
    max = 51.48                # [N] at full output
    neutral = 1500             # [us]
    range = 400                # [us] PWM span from neutral to full output
    deadzone = [1475, 1525]    # [us] inclusive: zero thrust
    valid = [1000, 2000]       # [us] exclusive: outside it zero thrust

    [drag]                     # body axes forward, right, down
    k = [48.3, 62.1, 69.0]     # [N/(m/s)^2] quadratic drag coefficients rho A Cd / 2
    bias = [0.0, 0.0, 0.5]     # [N] body force at rest
    fitted = [true, true, false]  # which k came from the calibration (the rest are defaults)

    [[thruster]]               # one per motor, in servo order (SERVO_OUTPUT_RAW servo1..)
    servo = 1
    factors = [0, 0, 1, 0, -1, 1]   # roll, pitch, yaw, throttle, forward, lateral (AP_Motors6DOF)

    [calibration]              # informative
    samples = 1200
    rms = 0.4                  # [N] residual of the fit

Every number is checked when loaded (finite, positive where it must be); a problem raises
:class:`ModelError` naming the key.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from protocol.thrusters import VECTORED_FACTORS, Factors

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

Array = NDArray[np.float64]
#: The shipped model of ArduSub SITL's vectored vehicle (identified by services/estimator/calibrate.py).
DEFAULT_MODEL = Path(__file__).resolve().parent / "models" / "ardusub_vectored.toml"


class ModelError(ValueError):
    """A vehicle model file or value that cannot be used."""


@dataclass(frozen=True, slots=True)
class Frame:
    """A motor frame: mixing factors (roll, pitch, yaw, throttle, forward, lateral) per motor."""

    name: str
    factors: tuple[Factors, ...]

    @property
    def directions(self) -> Array:
        """Body force direction of each thruster (forward, lateral, -throttle), shape (n, 3)."""
        f = np.asarray(self.factors, dtype=float)
        return np.stack([f[:, 4], f[:, 5], -f[:, 3]], axis=1)


#: AP_Motors6DOF::setup_motors, SUB_FRAME_VECTORED (protocol.thrusters).
VECTORED = Frame("vectored", VECTORED_FACTORS)
FRAMES: dict[str, Frame] = {"vectored": VECTORED}

#: SIM_Submarine's drag: rho A Cd / 2 with rho 1023.6 kg/m^3, A = pi/4 (3V/4)^(2/3), V = 4/3 pi 0.2^3,
#: Cd (1.4, 1.8, 2.0) [N/(m/s)^2].
SITL_DRAG_K = (48.28491, 62.08060, 68.97844)


@dataclass(frozen=True, slots=True)
class ThrustCurve:
    """PWM -> thrust of one thruster (SIM_Submarine::calculate_forces)."""

    max: float = 51.48  # [N]
    neutral: float = 1500.0  # [us]
    range: float = 400.0  # [us]
    deadzone: tuple[float, float] = (1475.0, 1525.0)  # [us] inclusive
    valid: tuple[float, float] = (1000.0, 2000.0)  # [us] exclusive

    def thrust(self, pwm: float) -> float:
        """[N] of a PWM [us]."""
        if not (self.valid[0] < pwm < self.valid[1]) or self.deadzone[0] <= pwm <= self.deadzone[1]:
            return 0.0
        o = (pwm - self.neutral) / self.range
        return o * abs(o) * self.max


@dataclass(frozen=True, slots=True)
class VehicleModel:
    """Coefficients of the thrust model (module docstring)."""

    frame: Frame = VECTORED
    thrust: ThrustCurve = field(default_factory=ThrustCurve)
    drag: tuple[float, float, float] = SITL_DRAG_K  # [N/(m/s)^2] body forward, right, down
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [N]
    fitted: tuple[bool, bool, bool] = (False, False, False)
    name: str = "ArduSub vectored (SIM_Submarine nominal)"
    samples: int = 0
    fit_rms: float = 0.0  # [N]


def motor_thrusts(pwm: Sequence[float], model: VehicleModel) -> Array:
    """Thrust of each motor [N] from its PWM [us] (servo order)."""
    n = len(model.frame.factors)
    if len(pwm) < n:
        raise ModelError(f"need {n} PWMs for frame {model.frame.name}, got {len(pwm)}")
    return np.array([model.thrust.thrust(float(p)) for p in pwm[:n]])


def body_force(pwm: Sequence[float], model: VehicleModel) -> Array:
    """Thrusters' force in the body frame (forward, right, down) [N]."""
    return np.asarray(motor_thrusts(pwm, model) @ model.frame.directions)


def outputs_from_pwm(pwm: Sequence[float], model: VehicleModel) -> Array:
    """Motor outputs in [-1, 1] from PWMs [us] (``(pwm - neutral) / range``, clipped)."""
    n = len(model.frame.factors)
    o = (np.asarray(pwm[:n], dtype=float) - model.thrust.neutral) / model.thrust.range
    return np.asarray(np.clip(o, -1.0, 1.0))


def inputs_from_outputs(outputs: Sequence[float], model: VehicleModel) -> Array:
    """Invert AP_Motors6DOF's mixing ``out = M inputs``: the least-squares (minimum-norm)
    inputs (roll, pitch, yaw, throttle, forward, lateral) that give the motor ``outputs``."""
    m = np.asarray(model.frame.factors, dtype=float)
    o = np.asarray(outputs, dtype=float)
    return np.asarray(np.linalg.pinv(m) @ o)


def rotation(roll: float, pitch: float, yaw: float) -> Array:
    """Body (FRD) -> NED, ZYX Euler angles [rad]."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def water_velocity_body(pwm: Sequence[float], model: VehicleModel) -> Array:
    """Steady body water-relative velocity [m/s] whose drag balances the thrust (step 3)."""
    f = body_force(pwm, model) - np.asarray(model.bias)
    return np.asarray(np.sign(f) * np.sqrt(np.abs(f) / np.asarray(model.drag)))


def water_velocity(pwm: Sequence[float], attitude: Sequence[float], model: VehicleModel) -> Array:
    """Steady water-relative velocity NED [m/s] from the PWMs [us] and the attitude
    (roll, pitch, yaw) [rad]."""
    if len(attitude) != 3 or not all(math.isfinite(float(a)) for a in attitude):
        raise ModelError(f"attitude must be 3 finite angles [rad], got {attitude!r}")
    return np.asarray(rotation(*(float(a) for a in attitude)) @ water_velocity_body(pwm, model))


# ------------------------------------------------------------------ calibration fit
@dataclass(frozen=True, slots=True)
class SteadySample:
    """One telemetry sample of a steady leg in still water: PWMs [us], EKF velocity NED [m/s],
    attitude (roll, pitch, yaw) [rad]."""

    pwm: tuple[int, ...]
    v_ned: tuple[float, ...]
    attitude: tuple[float, ...]
    leg: int = 0


def fit_drag(samples: Sequence[SteadySample], frame: Frame = VECTORED, *, name: str = "calibrated",
             thrust: ThrustCurve | None = None, min_speed: float = 0.1,
             min_samples: int = 10, fit_bias: tuple[bool, bool, bool] = (False, False, True)) -> VehicleModel:
    """Least-squares fit of ``F_j = k_j u_j |u_j| (+ b_j)`` per body axis ``j`` [N] over the samples,
    ``F`` from the PWMs (steps 1-2), ``u`` the body velocity (in still water the water-relative
    velocity is the EKF's over-ground one). ``fit_bias[j]``: fit the rest force ``b_j`` too (else 0).
    By default only the vertical one is: a horizontal ``b`` would also soak up an offset of the EKF's
    velocity (0.035 m/s on SITL) and then read ``sqrt(|b| / k)`` of water velocity at rest. An axis
    with fewer than ``min_samples`` samples faster than ``min_speed`` [m/s], or without samples in
    both directions, keeps SIM_Submarine's coefficient and gets ``b_j = mean(F_j)`` if ``fit_bias[j]``."""
    model = VehicleModel(frame=frame, thrust=thrust or ThrustCurve())
    if not samples:
        raise ModelError("no samples to fit")
    forces = np.array([body_force(s.pwm, model) for s in samples])
    u = np.array([rotation(*s.attitude).T @ np.asarray(s.v_ned, dtype=float) for s in samples])
    k = list(SITL_DRAG_K)
    b = [0.0, 0.0, 0.0]
    fitted = [False, False, False]
    res: list[float] = []
    for j in range(3):
        moving = np.abs(u[:, j]) >= min_speed
        if int(moving.sum()) >= min_samples and len({np.sign(x) for x in u[moving, j]}) == 2:
            cols = [u[:, j] * np.abs(u[:, j])] + ([np.ones(len(u))] if fit_bias[j] else [])
            a = np.stack(cols, axis=1)
            sol, *_ = np.linalg.lstsq(a, forces[:, j], rcond=None)
            if not sol[0] > 0.0:
                raise ModelError(f"axis {j}: fitted drag coefficient {sol[0]:.3g} is not positive")
            k[j], fitted[j] = float(sol[0]), True
            b[j] = float(sol[1]) if fit_bias[j] else 0.0
            res.extend((forces[:, j] - a @ sol).tolist())
        elif fit_bias[j]:
            b[j] = float(forces[:, j].mean())
    rms = float(np.sqrt(np.mean(np.square(res)))) if res else 0.0
    return replace(model, drag=(k[0], k[1], k[2]), bias=(b[0], b[1], b[2]),
                   fitted=(fitted[0], fitted[1], fitted[2]), name=name, samples=len(samples), fit_rms=rms)


# ------------------------------------------------------------------ TOML
def _num(tbl: dict[str, Any], key: str, where: str, *, positive: bool = False) -> float:
    if key not in tbl:
        raise ModelError(f"{where}.{key} is missing")
    x = tbl[key]
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise ModelError(f"{where}.{key} must be a finite number, got {x!r}")
    if positive and x <= 0:
        raise ModelError(f"{where}.{key} must be > 0, got {x!r}")
    return float(x)


def _vec(tbl: dict[str, Any], key: str, where: str, n: int, *, positive: bool = False) -> tuple[float, ...]:
    x = tbl.get(key)
    if not isinstance(x, list) or len(x) != n:
        raise ModelError(f"{where}.{key} must be a list of {n} numbers, got {x!r}")
    return tuple(_num({key: v}, key, where, positive=positive) for v in x)


def loads(text: str) -> VehicleModel:
    """Parse a vehicle model file (module docstring)."""
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"not TOML: {exc}") from exc
    th = d.get("thrust", {})
    dz = _vec(th, "deadzone", "thrust", 2)
    va = _vec(th, "valid", "thrust", 2)
    curve = ThrustCurve(max=_num(th, "max", "thrust", positive=True), neutral=_num(th, "neutral", "thrust"),
                        range=_num(th, "range", "thrust", positive=True),
                        deadzone=(dz[0], dz[1]), valid=(va[0], va[1]))
    thrusters = d.get("thruster")
    if not isinstance(thrusters, list) or not thrusters:
        raise ModelError("[[thruster]] tables are missing")
    factors: list[Factors] = []
    for i, t in enumerate(thrusters[:32]):
        if int(_num(t, "servo", f"thruster[{i}]")) != i + 1:
            raise ModelError(f"thruster[{i}].servo must be {i + 1} (servo order)")
        f = _vec(t, "factors", f"thruster[{i}]", 6)
        factors.append((f[0], f[1], f[2], f[3], f[4], f[5]))
    dr = d.get("drag", {})
    k = _vec(dr, "k", "drag", 3, positive=True)
    b = _vec(dr, "bias", "drag", 3)
    fit = dr.get("fitted", [False, False, False])
    if not (isinstance(fit, list) and len(fit) == 3 and all(isinstance(x, bool) for x in fit)):
        raise ModelError(f"drag.fitted must be a list of 3 booleans, got {fit!r}")
    cal = d.get("calibration", {})
    name = d.get("name", "")
    frame = d.get("frame", "custom")
    if not isinstance(name, str) or not isinstance(frame, str):
        raise ModelError("name and frame must be strings")
    return VehicleModel(frame=Frame(frame, tuple(factors)), thrust=curve, drag=(k[0], k[1], k[2]),
                        bias=(b[0], b[1], b[2]), fitted=(fit[0], fit[1], fit[2]), name=name,
                        samples=int(cal.get("samples", 0)), fit_rms=float(cal.get("rms", 0.0)))


def load(path: str) -> VehicleModel:
    """Read a vehicle model file."""
    with open(path, encoding="utf-8") as f:
        return loads(f.read())


def _fmt(x: float) -> str:
    return repr(round(float(x), 6))


def dumps(model: VehicleModel, comment: str = "") -> str:
    """The model as a vehicle model file (module docstring)."""
    t = model.thrust
    lines = [f"# {line}" for line in comment.splitlines()] + [
        f"name = {model.name!r}".replace("'", '"'),
        f'frame = "{model.frame.name}"',
        "",
        "[thrust]",
        f"max = {_fmt(t.max)}",
        f"neutral = {_fmt(t.neutral)}",
        f"range = {_fmt(t.range)}",
        f"deadzone = [{_fmt(t.deadzone[0])}, {_fmt(t.deadzone[1])}]",
        f"valid = [{_fmt(t.valid[0])}, {_fmt(t.valid[1])}]",
        "",
        "[drag]",
        "k = [" + ", ".join(_fmt(x) for x in model.drag) + "]",
        "bias = [" + ", ".join(_fmt(x) for x in model.bias) + "]",
        "fitted = [" + ", ".join("true" if x else "false" for x in model.fitted) + "]",
        "",
        "[calibration]",
        f"samples = {model.samples}",
        f"rms = {_fmt(model.fit_rms)}",
    ]
    for i, f in enumerate(model.frame.factors):
        lines += ["", "[[thruster]]", f"servo = {i + 1}", "factors = [" + ", ".join(_fmt(x) for x in f) + "]"]
    return "\n".join(lines) + "\n"
