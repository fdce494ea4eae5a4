"""A picture of a recorded mission (``uuv plot FILE.mcap -o mission.png``).

Top: the map (with ``--scenario``), every plan (older ones fainter), the vehicle's true track
(``sim/truth``) and its estimated track (``nav``), the true current as arrows along the track,
collisions. Below, against time: the controller's cross-track error, the speed over ground (true
and estimated), and each component of the current estimate (with its 1-σ band) against the truth.

Needs the optional extra ``.[plot]`` (matplotlib). Styles are shared with ``python -m sim.paper
--plot`` through :mod:`sim.plotstyle`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from deploy.record import read_recording
from protocol.messages import CurrentEstimate, Event, NavState, Plan, Setpoint, Truth
from protocol.scenario import Scenario


@dataclass
class Mission:
    """A recording split by message type, times relative to its first message [s]."""

    t0: float = 0.0
    truth: list[tuple[float, Truth]] = field(default_factory=list)
    nav: list[tuple[float, NavState]] = field(default_factory=list)
    plans: list[tuple[float, Plan]] = field(default_factory=list)
    current: list[tuple[float, CurrentEstimate]] = field(default_factory=list)
    setpoints: list[tuple[float, Setpoint]] = field(default_factory=list)
    events: list[tuple[float, Event]] = field(default_factory=list)


def load_mission(path: Path) -> Mission:
    m = Mission()
    sinks = {Truth: m.truth, NavState: m.nav, Plan: m.plans, CurrentEstimate: m.current,
             Setpoint: m.setpoints, Event: m.events}
    first = None
    for r in read_recording(path):
        if first is None:
            first = r.log_time
        sink = sinks.get(type(r.message))
        if sink is not None:
            sink.append((r.log_time - first, r.message))  # type: ignore[arg-type]
    m.t0 = first or 0.0
    return m


def rows(vectors: Iterable[Sequence[float]]) -> np.ndarray:
    """Vectors of 2 or 3 components as the rows of one array, a missing z as NaN (left out of the
    lines): a recording may mix them, e.g. a 2D map's estimates beside 3D navigation, or the
    estimates of an estimator restarted in another dimension."""
    vs = [tuple(v) for v in vectors]
    out = np.full((len(vs), max((len(v) for v in vs), default=0)), np.nan)
    for i, v in enumerate(vs):
        out[i, : len(v)] = v
    return out


def _speed(vectors: Iterable[Sequence[float]]) -> np.ndarray:
    """|v| of each vector [m/s], over the components it has."""
    return np.sqrt(np.nansum(np.square(rows(vectors)), axis=1))


def plot_mission(m: Mission, out: Path, *, scenario: Scenario | None = None,
                 title: str = "") -> dict[str, float]:
    """Write the picture to ``out``; returns the figures it shows (largest cross-track [m], ...)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim import plotstyle as ps

    fig = plt.figure(figsize=(9, 11))
    grid = fig.add_gridspec(4, 1, height_ratios=[3.2, 1, 1, 1])
    ax = fig.add_subplot(grid[0])
    if scenario is not None:
        occ = scenario.occupancy()
        ps.draw_occupancy(ax, occ if occ.ndim == 2 else occ.any(axis=2), scenario.cell_size,
                          getattr(scenario, "origin", None))
    n = len(m.plans)
    distinct: list[Plan] = []
    for _, p in m.plans:  # the planner re-sends its plan every second: draw each revision once
        if not distinct or (p.goal_id, p.seq, p.stamp) != (distinct[-1].goal_id, distinct[-1].seq,
                                                           distinct[-1].stamp):
            distinct.append(p)
    for i, p in enumerate(distinct):
        w = rows(p.waypoints)
        last = i == len(distinct) - 1
        ax.plot(w[:, 0], w[:, 1], **ps.PLAN, alpha=1.0 if last else 0.15 + 0.5 * i / max(1, len(distinct)),
                label="plan" if last else None)
    if m.truth:
        tp = rows(t.position for _, t in m.truth)
        ax.plot(tp[:, 0], tp[:, 1], **ps.TRUE_TRACK, label="true track")
        step = max(1, len(m.truth) // 12)
        cur = rows(t.current for _, t in m.truth[::step])
        ax.quiver(tp[::step, 0], tp[::step, 1], cur[:, 0], cur[:, 1], **ps.CURRENT, label="current (true)")
        hits = [t.position for _, t in m.truth if t.collided]
        if hits:
            h = rows(hits)
            ax.plot(h[:, 0], h[:, 1], **ps.COLLISION, label="collision")
    if m.nav:
        npos = rows(s.position for _, s in m.nav)
        ax.plot(npos[:, 0], npos[:, 1], **ps.EST_TRACK, label="estimated track (nav)")
    if distinct:
        goal = distinct[-1].waypoints[-1]
        ax.plot(goal[0], goal[1], **ps.GOAL, label="goal")
    ax.set_xlabel("x (north) [m]")
    ax.set_ylabel("y (east) [m]")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title or f"mission ({n} plan messages, {len(distinct)} revisions)", fontsize=9)

    summary: dict[str, float] = {"plans": float(len(distinct))}
    ax1 = fig.add_subplot(grid[1])
    if m.setpoints:
        t = np.array([t for t, _ in m.setpoints])
        xt = np.array([s.cross_track for _, s in m.setpoints])
        ax1.plot(t, xt, **ps.SERIES[0])
        summary["max_cross_track"] = float(xt.max())
    ax1.set_ylabel("cross-track [m]")
    ax2 = fig.add_subplot(grid[2], sharex=ax1)
    if m.truth:
        t = np.array([t for t, _ in m.truth])
        ax2.plot(t, _speed(s.velocity for _, s in m.truth), **ps.SERIES[0], label="true")
    if m.nav:
        t = np.array([t for t, _ in m.nav])
        ax2.plot(t, _speed(s.velocity for _, s in m.nav), **ps.SERIES[1], label="nav")
    ax2.set_ylabel("speed over ground [m/s]")
    ax2.legend(fontsize=7)
    ax3 = fig.add_subplot(grid[3], sharex=ax1)
    if m.current:
        t = np.array([t for t, _ in m.current])
        v = rows(c.velocity for _, c in m.current)
        s = rows(c.sigma for _, c in m.current)
        for k, name in enumerate("xyz"[: v.shape[1]]):
            ax3.plot(t, v[:, k], **ps.SERIES[k], label=f"estimate {name}")
            ax3.fill_between(t, v[:, k] - s[:, k], v[:, k] + s[:, k], color=ps.SERIES[k]["color"], alpha=0.15)
        if m.truth:
            tt = np.array([t for t, _ in m.truth])
            tc = rows(s.current for _, s in m.truth)
            for k in range(min(v.shape[1], tc.shape[1])):
                ax3.plot(tt, tc[:, k], **ps.TRUTH_SERIES, color=ps.SERIES[k]["color"])
            last, true = m.current[-1][1].velocity, m.truth[-1][1].current
            n = min(len(last), len(true))  # the components both have
            summary["final_current_error"] = float(np.linalg.norm(np.subtract(last[:n], true[:n])))
    ax3.set_ylabel("current [m/s]")
    ax3.set_xlabel("time [s]")
    ax3.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return summary
