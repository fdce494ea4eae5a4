"""Put a water-current field (CurrentField) on ``uuv/{v}/current_field`` for the planner's time / energy
goals.

    python -m deploy.current_field (--model SCENARIO.toml | --file F [--scenario SCENARIO.toml])
                                   [--time S] [--depth M] [--spacing M] [--id ID] [--source NAME]
                                   [--valid-for S] [--every S [--advance] [--count N]] [--wait]
                                   [--vehicle V] [--connect E] [--credentials F] [--timeout S] [--config F]

``--model``: the scenario's own ``[current]`` model, as the simulator builds it
(``sim.current_files.scenario_current``), sampled at sim time ``--time`` on the scenario's map: on its cell
centres, or on a coarser grid of ``--spacing`` metres covering them. ``--file``: a gridded current (``.npz``,
or NetCDF with the ``netcdf`` extra; ``sim.current_files.load_grid``) at ``--time`` and ``--depth``, on its
own nodes when its north / east axes are regular metres, else (or with ``--spacing``) on a regular grid over
its extent; with ``--scenario``, on that scenario's map as for ``--model`` (a lat / lon file is placed by the
scenario's ``[sim] origin``). Put once, or every ``--every`` seconds (the same message, for a planner that
starts late; ``--advance``: a time-varying model re-sampled at ``--time`` + the elapsed time, id ``ID.k``).
``--wait``: exit 0 when the planner adopts it, 3 when it refuses it, 1 without an answer. Message and rules:
docs/ICD.md, "CurrentField"; docs/planner.md, "A current field". Also the console script
``uuv-current-field``.
"""

from __future__ import annotations

import argparse
import math
import queue
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from deploy.cli_bus import open_bounded
from deploy.cli_text import EXIT_NO_ANSWER, EXIT_NO_PATH, EXIT_USAGE, CliError
from protocol import config, keys
from protocol.bus import DEFAULT_CONNECT, configure_logging, subscribe_decoded
from protocol.codec import ENCODING, encode
from protocol.errors import ProtocolError
from protocol.messages import CurrentField, Event

PROG = "python -m deploy.current_field"


def grid_over(lo: Sequence[float], hi: Sequence[float], spacing: float) -> tuple[int, ...]:
    """Node counts of a regular grid of ``spacing`` [m] from ``lo`` that reaches at least ``hi`` [m] on every
    axis (at least 2 nodes per axis)."""
    return tuple(max(2, int(math.ceil((h - a - 1e-9) / spacing)) + 1) for a, h in zip(lo, hi, strict=True))


def sample(model: Any, origin: np.ndarray, spacing: Sequence[float], shape: tuple[int, ...], t: float,
           ndim: int) -> np.ndarray:
    """``model.current_at`` (a ``sim.currents.CurrentField``) at every node, shape + (ndim,) [m/s]."""
    out = np.zeros(shape + (ndim,))
    sp = np.asarray(spacing, dtype=float)
    for idx in np.ndindex(*shape):
        out[idx] = np.asarray(model.current_at(origin + np.asarray(idx) * sp, t), dtype=float)[:ndim]
    return out


def _scenario(path: Path) -> Any:
    from protocol.scenario import ScenarioError, load_scenario

    try:
        return load_scenario(path)
    except ScenarioError as exc:
        raise CliError(str(exc), EXIT_USAGE) from exc


def _depth(sc: Any, given: float | None) -> float:
    if given is not None:
        return given
    t = sc.raw.get("sim", {}) if isinstance(sc.raw, dict) else {}
    return float(t.get("depth", 2.0)) if isinstance(t, dict) else 2.0


def _on_map(sc: Any, model: Any, t: float, spacing: float | None) -> tuple[np.ndarray, tuple[float, ...],
                                                                         tuple[float, ...]]:
    """A model sampled on the scenario's map: its cell centres, or a ``spacing`` grid covering them."""
    occ = sc.occupancy()
    lo = tuple(float(o) for o in sc.origin)
    hi = tuple(o + (n - 1) * sc.cell_size for o, n in zip(lo, occ.shape, strict=True))
    if spacing is None:
        shape, sp = tuple(int(n) for n in occ.shape), (sc.cell_size,) * occ.ndim
    else:
        shape = grid_over(lo, hi, spacing)
        sp = (spacing,) * occ.ndim
    return sample(model, np.array(lo), sp, shape, t, occ.ndim), lo, sp


def build(ns: argparse.Namespace, t: float, k: int | None = None) -> CurrentField:
    """The CurrentField the options describe, sampled at sim / file time ``t`` [s]."""
    from sim.current_files import load_grid, scenario_current
    from sim.current_models import CurrentError, Gridded

    fid = ns.id if k is None else f"{ns.id}.{k}"
    try:
        if ns.model is not None:
            sc = _scenario(ns.model)
            model = scenario_current(sc, _depth(sc, ns.depth))
            values, origin, sp = _on_map(sc, model, t, ns.spacing)
            source = ns.source or "model"
        else:
            data = load_grid(ns.file)
            source = ns.source or "file"
            if ns.scenario is not None:
                sc = _scenario(ns.scenario)
                model = Gridded(sc.ndim, data, depth=_depth(sc, ns.depth), geo_origin=sc.sim_origin)
                values, origin, sp = _on_map(sc, model, t, ns.spacing)
            else:
                if data.geographic:
                    raise CliError(f"{ns.file}: its axes are lat / lon; give --scenario (its map and "
                                   "[sim] origin place it in the local frame)", EXIT_USAGE)
                model = Gridded(2, data, depth=2.0 if ns.depth is None else ns.depth)
                axes = (data.north, data.east)
                steps = [np.diff(a) for a in axes]
                regular = all(len(s) > 0 and np.allclose(s, s[0], rtol=1e-6, atol=0.0) for s in steps)
                if regular and ns.spacing is None:
                    shape = (len(data.north), len(data.east))
                    sp = (float(steps[0][0]), float(steps[1][0]))
                else:
                    if ns.spacing is None:
                        raise CliError(f"{ns.file}: its north / east axes are not evenly spaced; give "
                                       "--spacing M (a regular grid over its extent) or --scenario",
                                       EXIT_USAGE)
                    shape = grid_over((data.north[0], data.east[0]), (data.north[-1], data.east[-1]),
                                      ns.spacing)
                    sp = (ns.spacing, ns.spacing)
                origin = (float(data.north[0]), float(data.east[0]))
                values = sample(model, np.array(origin), sp, shape, t, 2)
    except CurrentError as exc:
        raise CliError(str(exc), EXIT_USAGE) from exc
    stamp = time.time()
    until = stamp + ns.valid_for if ns.valid_for is not None else None
    return CurrentField.from_array(values, stamp=stamp, id=fid, origin=origin, spacing=sp, source=source,
                                   valid_until=until)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0].strip()
                                if __doc__ else None)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--model", type=Path, metavar="SCENARIO",
                     help="the scenario's [current] model on its map")
    src.add_argument("--file", type=Path, metavar="F", help="a gridded current (.npz, or .nc with the extra)")
    p.add_argument("--scenario", type=Path, help="with --file: sample it on this scenario's map")
    p.add_argument("--time", type=float, default=0.0, help="[s] sim time of the model, time into the file")
    p.add_argument("--depth", type=float, default=None,
                   help="[m] depth of a 2D map's field (default the scenario's [sim] depth, else 2)")
    p.add_argument("--spacing", type=float, default=None,
                   help="[m] nodes of a regular grid of this spacing (default: the map's cells, the "
                        "file's nodes)")
    p.add_argument("--id", default=None, help="the field's id (default forecast-<UNIX s>)")
    p.add_argument("--source", default=None, help="CurrentField.source (default model or file)")
    p.add_argument("--valid-for", type=float, default=None, help="[s] valid this long from its stamp")
    p.add_argument("--every", type=float, default=None, help="[s] put it again every S seconds")
    p.add_argument("--advance", action="store_true",
                   help="with --every: re-sample a time-varying source at --time + elapsed, id ID.k")
    p.add_argument("--count", type=int, default=None, help="with --every: stop after N puts")
    p.add_argument("--wait", action="store_true",
                   help="wait for the planner's answer: 0 adopted, 3 refused, 1 no answer")
    p.add_argument("--vehicle", default=keys.DEFAULT_VEHICLE, help="vehicle id (default %(default)s)")
    p.add_argument("-e", "--connect", action="append", metavar="ENDPOINT",
                   help=f"router endpoint (default {DEFAULT_CONNECT}); repeatable")
    p.add_argument("--credentials", metavar="FILE", help="'user:password' file for a secured router")
    p.add_argument("--timeout", type=float, default=5.0,
                   help="[s] to wait for the router, and with --wait for the planner (default %(default)s)")
    config.add_arguments(p, log_level="WARNING")
    return p


def _check(p: argparse.ArgumentParser, ns: argparse.Namespace) -> None:
    for name in ("spacing", "every", "valid_for", "timeout"):
        v = getattr(ns, name)
        if v is not None and not (math.isfinite(v) and v > 0.0):
            p.error(f"--{name.replace('_', '-')} must be a number > 0, got {v:g}")
    if ns.scenario is not None and ns.model is not None:
        p.error("--scenario goes with --file (--model names the scenario already)")
    if (ns.advance or ns.count is not None) and ns.every is None:
        p.error("--advance and --count go with --every")
    if ns.count is not None and ns.count < 1:
        p.error("--count must be >= 1")
    if ns.id is None:
        ns.id = f"forecast-{int(time.time())}"


def _answer(events: queue.Queue[Event], fid: str, deadline: float) -> Event | None:
    while time.monotonic() < deadline:
        try:
            e = events.get(timeout=max(0.01, deadline - time.monotonic()))
        except queue.Empty:
            return None
        if e.kind == "current_field" and e.data.get("id") in (fid, None):
            return e
    return None


def run(ns: argparse.Namespace) -> int:
    import zenoh

    msg = build(ns, ns.time, 0 if ns.advance else None)
    print(f"current field {msg.id}: {' x '.join(map(str, msg.shape))} nodes from {list(msg.origin)} m every "
          f"{list(msg.spacing)} m, up to {float(np.sqrt((msg.values() ** 2).sum(-1)).max()):.3f} m/s, "
          f"{len(encode(msg))} bytes", file=sys.stderr)
    session = open_bounded(ns)
    events: queue.Queue[Event] = queue.Queue()
    sub = subscribe_decoded(session, keys.event(ns.vehicle), Event, events.put_nowait) if ns.wait else None
    t0 = time.monotonic()
    try:
        k = 0
        while True:
            session.put(keys.current_field(ns.vehicle), encode(msg), encoding=zenoh.Encoding(ENCODING),
                        congestion_control=zenoh.CongestionControl.BLOCK, priority=zenoh.Priority.DATA)
            k += 1
            if ns.wait and k == 1:
                e = _answer(events, msg.id, time.monotonic() + ns.timeout)
                if e is None:
                    print(f"{PROG}: no answer from the planner within {ns.timeout:g} s", file=sys.stderr)
                    return EXIT_NO_ANSWER
                print(f"planner: {e.message}", file=sys.stderr)
                if not e.data.get("accepted", False):
                    return EXIT_NO_PATH
            if ns.every is None or (ns.count is not None and k >= ns.count):
                return 0
            time.sleep(max(0.0, t0 + k * ns.every - time.monotonic()))  # the put period, not a wait
            if ns.advance:
                msg = build(ns, ns.time + (time.monotonic() - t0), k)
    except KeyboardInterrupt:
        return 0
    finally:
        if sub is not None:
            sub.undeclare()
        session.close()


def main(argv: Sequence[str] | None = None) -> int:
    p = parser()
    ns = config.parse(p, "cli", sys.argv[1:] if argv is None else list(argv))
    configure_logging("current_field", ns.log_level, json=bool(ns.log_json), vehicle=ns.vehicle)
    _check(p, ns)
    try:
        keys.check_vehicle(ns.vehicle)
        return run(ns)
    except (CliError, ProtocolError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return getattr(exc, "code", EXIT_USAGE)


if __name__ == "__main__":
    sys.exit(main())
