"""Kalman filter for the water current at the vehicle.

The paper takes the current v_cur "from the environment" (Sec. II-C, the input of eqs. (4)-(5)).
Onboard it is estimated from navigation: the vehicle moves over ground with its own velocity
through the water plus the current, so each navigation sample measures the current as

    z = v_ground - v_water                                                  [m/s]

Model (state c in R^2 or R^3, [m/s]):

* process: random walk, ``c(t + dt) = c(t) + w`` with ``Cov(w) = q * dt * I``; ``q`` is the
  process noise density [m^2/s^3] (how fast the current may wander);
* measurement: ``z = c + e`` with ``Cov(e) = (r + p_w) * I (+ R_w)``; ``r`` is the measurement
  noise variance [m^2/s^2], ``p_w`` [m^2/s^2] the variance of the through-water velocity when it
  is modelled from the command rather than reported (below), and ``R_w`` the covariance of a
  reported one (``water_cov``: a DVL's noise, the thrust model's error; services.estimator.sources).

``v_ground`` is NavState.velocity. ``v_water`` is NavState.water_velocity when the vehicle
reports it; otherwise it is modelled from the commanded through-water velocity u
(NavState.commanded) with the vehicle's first-order response ``v_w' = (sat(u) - v_w) / tau``
(``tau`` [s], 0 for an ideal vehicle with ``v_w = sat(u)``; ``sat`` limits |u| to ``max_speed``
[m/s]; the simulator uses the same model),
integrated exactly between samples with u held from the previous sample (zero-order hold):

    v_w(t + dt) = sat(u) + (v_w(t) - sat(u)) * exp(-dt / tau)

The model starts from the first command (the vehicle is assumed settled on it, which holds for a
drifting, disarmed vehicle commanded zero and for steady cruise); its uncertainty ``p_w`` starts
at ``max_speed^2`` and decays with ``exp(-2 dt / tau)``, so the first samples after the model
starts count little when the guess is wrong. Each change of command ``du`` adds
``(|du| * min(1, timing / tau))^2`` to ``p_w`` (``timing`` [s]: how far the command's effect
may be off in time, from link and telemetry latency), so samples taken while the vehicle is
accelerating count less than samples in steady motion.

Robustness:

* innovation gating: a sample whose squared Mahalanobis distance exceeds ``gate`` (chi-square,
  99.9 % by default) is rejected; after ``max_rejections`` consecutive rejections the
  covariance is reset to the prior and the sample accepted, so a real change of current (or a
  bad start) cannot lock the filter out;
* variable dt; samples not newer than the previous one are refused (``Outcome.STALE``; a
  repeat of the last stamp still updates the held command); after ``max_rejections`` older
  samples in a row the time base restarts (the sender's clock went back), keeping the estimate;
* non-finite or wrongly sized inputs raise :class:`FilterInputError` and leave the state
  unchanged;
* the covariance is kept symmetric with eigenvalues in ``[p_min, sigma0^2]``.

Pure: numpy + stdlib, no IO, no clock: every method takes ``now`` [s].
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

# chi-square quantiles at 99.9 % for 2 and 3 degrees of freedom
CHI2_999 = {2: 13.816, 3: 16.266}


class FilterInputError(ValueError):
    """An input the filter cannot use (non-finite, wrong length, bad parameter)."""


class Outcome(enum.Enum):
    """What :meth:`CurrentFilter.update` did with one navigation sample."""

    ACCEPTED = "accepted"  # measurement fused
    REJECTED = "rejected"  # failed the innovation gate
    RESET = "reset"  # accepted after max_rejections in a row, covariance reset to the prior
    NO_MEASUREMENT = "no_measurement"  # neither water velocity nor command: predicted only
    STALE = "stale"  # not newer than the previous sample: ignored


class Estimate(NamedTuple):
    """The current estimate: velocity [m/s], 1-sigma per axis [m/s], accepted samples."""

    velocity: tuple[float, ...]
    sigma: tuple[float, ...]
    samples: int


def _positive(name: str, x: float) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
        raise FilterInputError(f"{name} must be a finite number > 0, got {x!r}")
    return float(x)


class CurrentFilter:
    """Kalman filter for the current c [m/s] (see the module docstring).

    ``ndim``: 2 or 3; ``q``: process noise density [m^2/s^3]; ``r``: measurement noise
    variance [m^2/s^2]; ``tau``: vehicle velocity time constant [s] (>= 0); ``max_speed``: vehicle
    top speed through the water [m/s]; ``sigma0``: prior 1-sigma of the current [m/s] (also
    the ceiling of the reported sigma); ``gate``: squared Mahalanobis distance above which a
    sample is rejected; ``max_rejections``: consecutive rejections before a reset;
    ``timing``: uncertainty of when a command takes effect [s] (0 = exact);
    ``command_since_previous``: a sample's ``commanded`` has been in force since the previous
    sample (the controller reports the setpoint it sent after publishing the previous
    NavState), so the model integrates it over the interval that ends at this sample; False:
    it is in force from this sample on (zero-order hold of the previous command).
    """

    def __init__(self, ndim: int, q: float = 1e-3, r: float = 0.01, tau: float = 0.5,
                 max_speed: float = 2.0, *, sigma0: float = 1.0, gate: float | None = None,
                 max_rejections: int = 5, p_min: float = 1e-8, timing: float = 0.2,
                 command_since_previous: bool = False) -> None:
        if ndim not in (2, 3):
            raise FilterInputError(f"ndim must be 2 or 3, got {ndim!r}")
        self.ndim = ndim
        self.q = _positive("q", q)
        self.r = _positive("r", r)
        self.tau = 0.0 if tau == 0 and not isinstance(tau, bool) else _positive("tau", tau)
        self.max_speed = _positive("max_speed", max_speed)
        self.sigma0 = _positive("sigma0", sigma0)
        self.gate = _positive("gate", CHI2_999[ndim] if gate is None else gate)
        if isinstance(max_rejections, bool) or not isinstance(max_rejections, int) \
                or max_rejections < 1:
            raise FilterInputError(f"max_rejections must be an integer >= 1, got {max_rejections!r}")
        self.max_rejections = max_rejections
        self.p_min = _positive("p_min", p_min)
        self.timing = 0.0 if timing == 0 and not isinstance(timing, bool) else _positive("timing", timing)
        self.command_since_previous = bool(command_since_previous)
        self.p_max = self.sigma0 ** 2
        self._eye = np.eye(ndim)
        self.reset()

    def reset(self) -> None:
        """Forget everything: zero current with the prior covariance, no samples."""
        self.x = np.zeros(self.ndim)  # current estimate [m/s]
        self.P = self.p_max * self._eye  # its covariance [m^2/s^2]
        self.t: float | None = None  # time of the state [s]
        self.samples = 0  # accepted measurements
        self.rejected = 0  # gated out, in total
        self.resets = 0
        self.consecutive_rejections = 0
        self.consecutive_stale = 0
        self.last_accepted: float | None = None  # [s]
        self.last_sample: float | None = None  # [s] time of the last navigation sample
        self._v_w: Array | None = None  # modelled through-water velocity [m/s]
        self._p_w = self.max_speed ** 2  # its variance [m^2/s^2]
        self._u: Array | None = None  # command held since the last sample [m/s]

    def _rebase(self) -> None:
        """Keep the estimate but restart the time base and the water-velocity model."""
        self.t = self.last_sample = self.last_accepted = None
        self._v_w, self._u, self._p_w = None, None, self.max_speed ** 2

    # ----------------------------------------------------------------- helpers
    def _vec(self, name: str, v: Sequence[float] | None) -> Array | None:
        if v is None:
            return None
        try:
            a = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise FilterInputError(f"{name} must be {self.ndim} numbers, got {v!r:.60}") from exc
        if a.shape != (self.ndim,):
            raise FilterInputError(f"{name} must have {self.ndim} components, got shape {a.shape}")
        if not np.isfinite(a).all():
            raise FilterInputError(f"{name} must be finite, got {a.tolist()}")
        return a

    def _cov(self, name: str, m: Sequence[Sequence[float]] | None) -> Array | None:
        if m is None:
            return None
        try:
            a = np.asarray(m, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise FilterInputError(f"{name} must be a {self.ndim} x {self.ndim} matrix, "
                                   f"got {m!r:.60}") from exc
        if a.shape != (self.ndim, self.ndim) or not np.all(np.isfinite(a)):
            raise FilterInputError(f"{name} must be a finite {self.ndim} x {self.ndim} matrix, "
                                   f"got shape {a.shape}")
        m = a.tolist()
        n = self.ndim
        # np.allclose(a, a.T, atol=1e-12) and min eigenvalue >= -1e-12, without numpy's overhead
        # on a 2 x 2 / 3 x 3 (every sample): a + 1e-12 I positive definite suffices, else eigvalsh
        symmetric = all(abs(m[i][j] - m[j][i]) <= 1e-12 + 1e-5 * abs(m[j][i])
                        for i in range(n) for j in range(n))
        if not symmetric or not (_definite(m, 1e-12) or float(np.linalg.eigvalsh(a).min()) >= -1e-12):
            raise FilterInputError(f"{name} must be symmetric positive semi-definite")
        return a

    def _hold(self, u_new: Array | None) -> None:
        """Hold ``u_new`` from now on. A change of command adds model variance
        ``(|du| * min(1, timing / tau))^2``: the velocity error of a step ``du`` applied
        ``timing`` [s] earlier or later than the model assumes (link and telemetry latency)."""
        u = None if u_new is None else self._sat(u_new)
        if u is not None and self._u is not None and self._v_w is not None:
            k = 1.0 if self.tau == 0.0 else min(1.0, self.timing / self.tau)
            self._p_w = min(self.max_speed ** 2,
                            self._p_w + (float(np.linalg.norm(u - self._u)) * k) ** 2)
        self._u = u

    def _sat(self, u: Array) -> Array:
        n = float(np.linalg.norm(u))
        return u if n <= self.max_speed else u * (self.max_speed / n)

    def _bound(self, P: Array) -> Array:
        """Symmetric, eigenvalues clipped to [p_min, sigma0^2]."""
        P = 0.5 * (P + P.T)
        m = P.tolist()
        if _definite(m, -self.p_min) and _definite([[-x for x in row] for row in m], self.p_max):
            return P  # every eigenvalue inside (p_min, p_max) already: the clip would change nothing
        w, V = np.linalg.eigh(P)
        w = np.clip(w, self.p_min, self.p_max)
        return np.asarray((V * w) @ V.T)

    def _predicted_cov(self, now: float) -> Array:
        dt = 0.0 if self.t is None else max(0.0, now - self.t)
        return self._bound(self.P + self.q * dt * self._eye)

    # ----------------------------------------------------------------- the filter
    def predict(self, now: float) -> None:
        """Advance the state to ``now`` [s] (random walk: covariance grows by q * dt).
        A ``now`` before the state's time is ignored."""
        now = float(now)
        if not math.isfinite(now):
            raise FilterInputError(f"now must be finite, got {now!r}")
        if self.t is not None and now <= self.t:
            return
        self.P = self._predicted_cov(now)
        self.t = now

    def update(self, now: float, nav_velocity: Sequence[float],
               water_velocity: Sequence[float] | None = None,
               commanded: Sequence[float] | None = None,
               water_cov: Sequence[Sequence[float]] | None = None) -> Outcome:
        """Fuse one navigation sample taken at ``now`` [s].

        ``nav_velocity``: over ground [m/s]; ``water_velocity``: through the water as reported
        by the vehicle [m/s] or None; ``commanded``: the velocity setpoint through the water
        [m/s] in force from now on, or None; ``water_cov``: the covariance [m^2/s^2] of
        ``water_velocity`` (ndim x ndim; default 0: exact). Raises :class:`FilterInputError`
        (state unchanged) for non-finite or wrongly sized inputs.
        """
        if isinstance(now, bool) or not isinstance(now, (int, float)) or not math.isfinite(now):
            raise FilterInputError(f"now must be a finite time [s], got {now!r}")
        now = float(now)
        v_g = self._vec("nav_velocity", nav_velocity)
        v_rep = self._vec("water_velocity", water_velocity)
        u_new = self._vec("commanded", commanded)
        r_w = self._cov("water_cov", water_cov)
        if v_g is None:
            raise FilterInputError("nav_velocity (over ground [m/s]) is required")
        if self.last_sample is not None and now <= self.last_sample:
            if now == self.last_sample:  # a repeat of the last sample: keep only its new command
                self._hold(u_new)
                return Outcome.STALE
            self.consecutive_stale += 1
            if self.consecutive_stale < self.max_rejections:
                return Outcome.STALE
            self._rebase()  # the sender's clock went back for good: restart the time base
        self.consecutive_stale = 0

        # through-water velocity: reported, or the first-order model under the held command
        dt = None if self.last_sample is None else now - self.last_sample
        if self.command_since_previous and dt is not None:
            self._hold(u_new)  # the command that drove the vehicle since the previous sample
        v_w, p_w = self._water_velocity(dt, v_rep, u_new, v_g)
        self.last_sample = now
        if not (self.command_since_previous and dt is not None):
            self._hold(u_new)
        self.predict(now)
        if v_w is None:
            return Outcome.NO_MEASUREMENT

        # Kalman update with H = I, gated on the innovation
        z = v_g - v_w
        y = z - self.x
        R = (self.r + p_w) * self._eye
        if v_rep is not None and r_w is not None:
            R = R + r_w
        S = self.P + R
        d2 = float(y @ np.linalg.solve(S, y))
        outcome = Outcome.ACCEPTED
        if not d2 <= self.gate:
            self.consecutive_rejections += 1
            if self.consecutive_rejections < self.max_rejections:
                self.rejected += 1
                return Outcome.REJECTED
            self.P = self.p_max * self._eye  # reset: trust the data again
            self.resets += 1
            S = self.P + R
            outcome = Outcome.RESET
        self.consecutive_rejections = 0
        K = self.P @ np.linalg.inv(S)
        self.x = self.x + K @ y
        ikh = self._eye - K
        self.P = self._bound(ikh @ self.P @ ikh.T + K @ R @ K.T)  # Joseph form
        self.samples += 1
        self.last_accepted = now
        return outcome

    def _water_velocity(self, dt: float | None, v_rep: Array | None, u_new: Array | None,
                        v_g: Array) -> tuple[Array | None, float]:
        """The through-water velocity at this sample [m/s] and its variance [m^2/s^2]."""
        if v_rep is not None:  # reported: use it, and restart the model from it
            self._v_w, self._p_w = v_rep.copy(), 0.0
            return v_rep, 0.0
        if self._v_w is not None and self._u is not None and dt is not None:
            e = math.exp(-dt / self.tau) if self.tau > 0.0 else 0.0
            self._v_w = self._u + (self._v_w - self._u) * e
            self._p_w *= e * e
            return self._v_w.copy(), self._p_w
        # model not running yet (first sample or no command held): start it if we can
        if u_new is not None:  # assume the vehicle has settled on its command, uncertain
            self._v_w = self._sat(u_new)
            self._p_w = self.max_speed ** 2
        else:
            self._v_w = None
        return None, self._p_w

    # ----------------------------------------------------------------- output
    def estimate(self, now: float) -> Estimate:
        """The estimate at ``now`` [s]: the current [m/s], its 1-sigma per axis [m/s] grown by
        the random walk since the last sample (capped at ``sigma0``), and the sample count.
        Does not change the state."""
        now = float(now)
        if not math.isfinite(now):
            raise FilterInputError(f"now must be finite, got {now!r}")
        P = self._predicted_cov(now)
        sigma = np.sqrt(np.clip(np.diag(P), 0.0, self.p_max))
        return Estimate(tuple(float(v) for v in self.x), tuple(float(s) for s in sigma), self.samples)

    def covariance(self, now: float) -> Array:
        """The covariance of the estimate at ``now`` [s] [m^2/s^2] (grown by the random walk,
        bounded as :meth:`estimate`'s sigma). Does not change the state."""
        now = float(now)
        if not math.isfinite(now):
            raise FilterInputError(f"now must be finite, got {now!r}")
        return self._predicted_cov(now)

    def age(self, now: float) -> float:
        """Seconds [s] since the last accepted measurement (inf if none)."""
        if self.last_accepted is None:
            return math.inf
        return max(0.0, float(now) - self.last_accepted)


def _definite(m: list[list[float]], shift: float) -> bool:
    """Whether the symmetric 2 x 2 or 3 x 3 ``m + shift I`` is positive definite (its leading
    principal minors are positive: Sylvester's criterion)."""
    a = m[0][0] + shift
    if not a > 0.0:
        return False
    d = m[1][1] + shift
    minor2 = a * d - m[0][1] * m[1][0]
    if not minor2 > 0.0:
        return False
    if len(m) == 2:
        return True
    e = m[2][2] + shift
    det = (a * (d * e - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * e - m[1][2] * m[2][0])
           + m[0][2] * (m[1][0] * m[2][1] - d * m[2][0]))
    return det > 0.0
