"""Online refinement of the thrust model's drag from a water track (pure: numpy + stdlib, no clock).

While the vehicle's velocity through the water is measured (a DVL water track), each well-excited
sample of ``(F, u)`` -- ``F`` the body force of the thrust model's balance (the thrusters' force from
the PWMs minus the model's bias and ``mass * a``, as services/estimator/sources.py computes it), ``u``
the water-track velocity in the body frame -- is a measurement of the drag ``F_j = k_j u_j |u_j|``
(``+ b_j`` with :attr:`DragFitConfig.fit_bias`) per body axis ``j``. :class:`DragFit` keeps the last
:attr:`DragFitConfig.window` accepted samples of each axis and fits ``k_j`` by least squares over them;
an axis is ``in_use`` once it has enough samples over a spread of speeds, its relative standard error
is small and a constant force fitted alongside (a tether's pull, which one speed cannot tell from drag)
is not significant. Why a sliding window, what counts as excited, what is refused: docs/currents.md,
"Refining the drag online".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
AXES = ("forward", "right", "down")
OFF, LEARNING, IN_USE = "off", "learning", "in_use"


class DragFitError(ValueError):
    """A sample or parameter the drag fit cannot use (the fit is unchanged)."""


def _pos(name: str, x: float) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
        raise DragFitError(f"{name} must be a finite number > 0, got {x!r}")
    return float(x)


@dataclass(frozen=True, slots=True)
class DragFitConfig:
    """``model_k`` [N/(m/s)^2]: the thrust model's drag per body axis (the prior and the bounds);
    ``window``: accepted samples kept per axis; ``min_interval`` [s]: at most one sample this often
    (the A50 water-tracks at 2 Hz: the samples between two reports repeat one measurement);
    excitation: ``|u_j| >= min_speed`` [m/s], ``|a_j| <= max_accel`` [m/s^2] and no thruster
    pushing along the axis inside its deadzone; ``in_use`` with ``min_samples`` samples whose signed
    speeds ``u_j`` span at least ``min_spread`` [m/s], a relative standard error ``<= max_rel_se``
    and, unless ``fit_bias``, no significant constant force in a joint fit of ``k u|u| + b``
    (``|b| > max_offset`` [N] and beyond 3 of its standard errors); ``bounds``: ``k`` within this
    factor range of ``model_k`` (a sample whose own ``F / (u|u|)`` lies outside is refused);
    ``outlier``: a sample whose residual exceeds this many robust sigmas (1.4826 MAD, at least
    ``outlier_floor`` [N]) of the window's fit is refused; ``fit_bias``: per axis, fit a constant
    force ``b_j`` too; ``rel_floor``: the least relative force error the thrust model's systematic
    term takes where the fit is in use (:meth:`DragFit.sigma_rel`; docs/currents.md)."""

    model_k: tuple[float, float, float]
    window: int = 240
    min_interval: float = 0.4
    min_speed: float = 0.12
    max_accel: float = 0.15
    min_samples: int = 30
    min_spread: float = 0.15
    max_rel_se: float = 0.03
    max_offset: float = 1.0
    bounds: tuple[float, float] = (0.3, 3.0)
    outlier: float = 5.0
    outlier_floor: float = 0.5
    fit_bias: tuple[bool, bool, bool] = (False, False, False)
    rel_floor: float = 0.1

    def __post_init__(self) -> None:
        if len(self.model_k) != 3:
            raise DragFitError(f"model_k must have 3 values, got {self.model_k!r}")
        for j, k in enumerate(self.model_k):
            _pos(f"model_k[{j}]", k)
        for name in ("min_interval", "min_speed", "max_accel", "min_spread", "max_rel_se", "max_offset",
                     "outlier", "outlier_floor", "rel_floor"):
            _pos(name, getattr(self, name))
        for name in ("window", "min_samples"):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, int) or x < 3:
                raise DragFitError(f"{name} must be an integer >= 3, got {x!r}")
        if self.min_samples > self.window:
            raise DragFitError(f"min_samples ({self.min_samples}) must not exceed window ({self.window})")
        lo, hi = (_pos("bounds[0]", self.bounds[0]), _pos("bounds[1]", self.bounds[1]))
        if not lo < 1.0 < hi:
            raise DragFitError(f"bounds must bracket 1, got {self.bounds!r}")
        if len(self.fit_bias) != 3 or not all(isinstance(b, bool) for b in self.fit_bias):
            raise DragFitError(f"fit_bias must be 3 booleans, got {self.fit_bias!r}")


@dataclass(frozen=True, slots=True)
class AxisFit:
    """One body axis's fit: ``state`` (``learning`` or ``in_use``), ``k`` [N/(m/s)^2] (the model's
    until there is a fit), ``samples`` in the window, ``rel_se`` (None without a fit), ``bias`` [N]
    (0 unless fitted), ``rms`` [N] of the residuals, ``spread`` [m/s] of the window's speeds,
    ``offset`` [N] the constant force of the joint fit ``k u|u| + b`` (None without one)."""

    state: str
    k: float
    model_k: float
    samples: int
    rel_se: float | None
    bias: float
    rms: float | None
    spread: float = 0.0
    offset: float | None = None


class _Fit(NamedTuple):
    k: float
    b: float
    rel_se: float  # of k
    se_b: float  # [N] of b (0 without it)
    rms: float  # [N]


class _Axis:
    """The window of one axis: regressor ``phi = u|u|`` and force ``f``, newest last."""

    def __init__(self, n: int, model_k: float, bias: bool, cfg: DragFitConfig) -> None:
        self.phi = np.zeros(n)
        self.f = np.zeros(n)
        self.n = 0  # samples held
        self.i = 0  # next slot
        self.model_k, self.bias_on, self.cfg = model_k, bias, cfg
        self.fit: _Fit | None = None
        self.joint: _Fit | None = None  # k u|u| + b, whatever fit_bias says: the constant force seen

    def arrays(self) -> tuple[Array, Array]:
        return self.phi[: self.n], self.f[: self.n]

    @staticmethod
    def solve(phi: Array, f: Array, bias: bool) -> _Fit | None:
        """Least squares ``f = k phi (+ b)``, or None when not determined."""
        n = phi.shape[0]
        cols = [phi] + ([np.ones(n)] if bias else [])
        a = np.stack(cols, axis=1)
        p = a.shape[1]
        if n <= p:
            return None
        ata = a.T @ a
        if not np.all(np.isfinite(ata)) or np.linalg.cond(ata) > 1e12:
            return None
        inv = np.linalg.inv(ata)
        sol = inv @ (a.T @ f)
        r = f - a @ sol
        s2 = float(r @ r) / (n - p)
        k = float(sol[0])
        if not k > 0.0:
            return None
        se = math.sqrt(max(0.0, s2 * float(inv[0, 0])))
        se_b = math.sqrt(max(0.0, s2 * float(inv[1, 1]))) if bias else 0.0
        return _Fit(k, float(sol[1]) if bias else 0.0, se / k, se_b, math.sqrt(float(r @ r) / n))

    def push(self, phi: float, f: float) -> None:
        self.phi[self.i], self.f[self.i] = phi, f
        self.i = (self.i + 1) % self.phi.shape[0]
        self.n = min(self.n + 1, self.phi.shape[0])
        p, fs = self.arrays()
        self.fit = self.solve(p, fs, self.bias_on)
        self.joint = self.fit if self.bias_on else self.solve(p, fs, True)

    def spread(self) -> float:
        """[m/s] the range of the window's signed speeds ``u``."""
        phi, _ = self.arrays()
        if self.n == 0:
            return 0.0
        u = np.sign(phi) * np.sqrt(np.abs(phi))
        return float(u.max() - u.min())

    def offset_significant(self) -> bool:
        """The joint fit sees a constant force that the drag alone does not explain."""
        j = self.joint
        return j is None or (abs(j.b) > self.cfg.max_offset and abs(j.b) > 3.0 * j.se_b)

    def in_use(self) -> bool:
        c, fit = self.cfg, self.fit
        if fit is None or self.n < c.min_samples or self.spread() < c.min_spread:
            return False
        if not self.bias_on and self.offset_significant():
            return False
        lo, hi = c.bounds
        return fit.rel_se <= c.max_rel_se and lo * self.model_k < fit.k < hi * self.model_k

    def summary(self) -> AxisFit:
        spread = self.spread()
        offset = None if self.joint is None else self.joint.b
        if self.fit is None:
            return AxisFit(LEARNING, self.model_k, self.model_k, self.n, None, 0.0, None, spread, offset)
        lo, hi = self.cfg.bounds
        k = min(max(self.fit.k, lo * self.model_k), hi * self.model_k)
        return AxisFit(IN_USE if self.in_use() else LEARNING, k, self.model_k, self.n, self.fit.rel_se,
                       self.fit.b, self.fit.rms, spread, offset)


class DragFit:
    """The drag coefficients of the body axes refined from water-track samples (module docstring).
    :meth:`add` takes one sample; :meth:`k`, :meth:`in_use`, :meth:`rel_se` and :meth:`bias` are
    what the thrust model uses; :meth:`axes` is the status."""

    def __init__(self, cfg: DragFitConfig) -> None:
        self.cfg = cfg
        self._axes = [_Axis(cfg.window, float(cfg.model_k[j]), cfg.fit_bias[j], cfg) for j in range(3)]
        self._last_t: float | None = None
        self.accepted = 0  # samples that at least one axis took

    def add(self, t: float, force: Sequence[float] | Array, u: Sequence[float] | Array,
            accel: Sequence[float] | Array,
            deadzone: Sequence[bool] = (False, False, False)) -> tuple[bool, bool, bool]:
        """One sample at time ``t`` [s]: the body force ``force`` [N] of the balance, the water-track
        velocity ``u`` [m/s] and the acceleration ``accel`` [m/s^2], body axes (forward, right, down),
        and per axis whether a thruster pushing along it sits inside its deadzone. Returns which axes
        took it (none within ``min_interval`` of the previous accepted sample, or without
        excitation). Raises :class:`DragFitError` for non-finite or wrongly sized input and for an
        outlier (``F / (u|u|)`` outside the bounds, a residual beyond ``outlier`` robust sigmas, a
        force against the motion); the fit is then unchanged."""
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise DragFitError(f"t must be a finite time [s], got {t!r}")
        f, v, a = _vec3("force", force), _vec3("u", u), _vec3("accel", accel)
        if len(deadzone) != 3 or not all(isinstance(d, (bool, np.bool_)) for d in deadzone):
            raise DragFitError(f"deadzone must be 3 booleans, got {deadzone!r}")
        c = self.cfg
        if self._last_t is not None and 0.0 <= t - self._last_t < c.min_interval:
            return (False, False, False)
        take: list[tuple[int, float, float]] = []
        for j, ax in enumerate(self._axes):
            if abs(v[j]) < c.min_speed or abs(a[j]) > c.max_accel or bool(deadzone[j]):
                continue
            phi = float(v[j] * abs(v[j]))
            self._check(j, ax, phi, float(f[j]))
            take.append((j, phi, float(f[j])))
        for j, phi, fj in take:
            self._axes[j].push(phi, fj)
        if take:
            self._last_t = float(t)
            self.accepted += 1
        return (any(j == 0 for j, *_ in take), any(j == 1 for j, *_ in take), any(j == 2 for j, *_ in take))

    def _check(self, j: int, ax: _Axis, phi: float, f: float) -> None:
        """Raise for an outlier on axis ``j`` (:meth:`add`)."""
        c = self.cfg
        lo, hi = c.bounds
        name = AXES[j]
        if not ax.bias_on:
            k_i = f / phi
            if not lo * ax.model_k <= k_i <= hi * ax.model_k:
                raise DragFitError(f"{name}: the sample's drag F/(u|u|) = {k_i:.4g} N/(m/s)^2 is outside "
                                   f"{lo:g}-{hi:g} x the model's {ax.model_k:.4g} (F {f:.3g} N, "
                                   f"u {math.copysign(math.sqrt(abs(phi)), phi):.3g} m/s)")
        if ax.fit is not None and ax.n >= c.min_samples:
            k, b = ax.fit.k, ax.fit.b
            p, fs = ax.arrays()
            mad = float(np.median(np.abs(fs - (k * p + b))))
            limit = c.outlier * max(1.4826 * mad, c.outlier_floor)
            r = f - (k * phi + b)
            if abs(r) > limit:
                raise DragFitError(f"{name}: the sample's force {f:.3g} N is {r:+.3g} N from the fit's "
                                   f"(limit {limit:.3g} N): an outlier")

    def axes(self) -> tuple[AxisFit, AxisFit, AxisFit]:
        a = [ax.summary() for ax in self._axes]
        return a[0], a[1], a[2]

    def in_use(self) -> Array:
        return np.array([ax.in_use() for ax in self._axes])

    def terms(self) -> tuple[tuple[bool, float, float, float], ...]:
        """Per axis ``(in_use, k, bias, sigma_rel)`` as :meth:`in_use`, :meth:`k`, :meth:`bias` and
        :meth:`sigma_rel` give them, in one pass (the thrust model asks for them every sample);
        ``k``, ``bias`` and ``sigma_rel`` are the model's k, 0 and NaN on an axis not in use."""
        out = []
        lo, hi = self.cfg.bounds
        for ax in self._axes:
            fit = ax.fit
            if fit is None or not ax.in_use():
                out.append((False, ax.model_k, 0.0, math.nan))
                continue
            k = min(max(fit.k, lo * ax.model_k), hi * ax.model_k)
            out.append((True, k, fit.b, max(fit.rel_se, self.cfg.rel_floor)))
        return tuple(out)

    def k(self) -> Array:
        """[N/(m/s)^2] per axis: the fit's where it is in use, the model's elsewhere."""
        return np.array([a.k if a.state == IN_USE else a.model_k for a in self.axes()])

    def bias(self) -> Array:
        """[N] per axis: the fitted constant force where it is in use, 0 elsewhere."""
        return np.array([a.bias if a.state == IN_USE else 0.0 for a in self.axes()])

    def rel_se(self) -> Array:
        """Per axis: the fit's relative standard error of ``k`` where it is in use, NaN elsewhere."""
        return np.array([a.rel_se if a.state == IN_USE and a.rel_se is not None else math.nan
                         for a in self.axes()])

    def sigma_rel(self) -> Array:
        """Per axis: the relative force error of the thrust model's systematic term where the fit is
        in use, ``max(rel_se, rel_floor)`` (``rel_se`` of correlated samples is optimistic, and the
        fitted ``k`` is an effective one over the speeds seen); NaN elsewhere."""
        return np.maximum(self.rel_se(), self.cfg.rel_floor)

    def status(self, enabled: bool = True) -> dict[str, object]:
        """The estimator status's ``drag_fit`` (docs/ICD.md): per body axis (forward, right, down)."""
        a = self.axes()
        return {"state": [x.state if enabled else OFF for x in a],
                "k": [round(x.k, 4) for x in a], "model_k": [round(x.model_k, 4) for x in a],
                "samples": [x.samples for x in a],
                "rel_se": [None if x.rel_se is None else round(x.rel_se, 5) for x in a],
                "bias": [round(x.bias, 4) for x in a],
                "spread": [round(x.spread, 3) for x in a],
                "offset": [None if x.offset is None else round(x.offset, 3) for x in a]}


def _vec3(name: str, v: Sequence[float] | Array) -> Array:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DragFitError(f"{name} must be numbers, got {v!r:.60}") from exc
    if a.shape != (3,):
        raise DragFitError(f"{name} must have 3 components, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DragFitError(f"{name} must be finite, got {a.tolist()}")
    return a
