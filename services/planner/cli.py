"""The offline ``plan`` and ``compile`` commands (docs/ICD.md, "Commands").

``python -m services.planner plan --map FILE --start X,Y[,Z] --goal X,Y[,Z] [--method paper|field] [--smooth]
[--json] [--k-g K]`` -- cell coordinates.  Exit status: 0 path found, 3 no path exists or was found (the paper
method trapped), 2 bad input with one line on stderr (no traceback).  ``--json`` prints one object
``{"reached", "path" (cells), "length" (cells), "method", "planning_ms", "error"?}``.

``python -m services.planner compile [KERNEL ...] [--parent PID] [--nice N]`` -- compile the field's
kernels (default: every one) into numba's on-disk cache, or load them from it; one line ``compiled NAME
SECONDS s`` per kernel as it is ready.  ``--parent``: exit when process PID does; ``--nice``: lower this
process's priority (the planner service starts it with both).  Exit status 0, or 2 with one line on stderr
for an unknown kernel (docs/planner.md, "Cold start and memory").
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence

EXIT_OK, EXIT_BAD_INPUT, EXIT_NO_PATH = 0, 2, 3


class _BadInput(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise _BadInput(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m services.planner plan", description="Plan one path on a map file (cells).")
    p.add_argument("--map", required=True, help="map file: .npy, Moving AI .map or .3dmap")
    p.add_argument("--start", required=True, help="start cell X,Y[,Z]")
    p.add_argument("--goal", required=True, help="goal cell X,Y[,Z]")
    p.add_argument("--method", default="field", help="field (default, optimal) or paper (eqs. 1-3)")
    p.add_argument("--smooth", action="store_true", help="any-angle line-of-sight smoothing")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--k-g", type=float, default=0.5, help="paper eq. (2) gain, 0 < k_g <= 1 (default 0.5)")
    return p


def _coords(text: str, name: str) -> tuple[int, ...]:
    parts = [t.strip() for t in text.split(",")]
    try:
        vals = [float(t) for t in parts]
    except ValueError:
        raise _BadInput(f"--{name} {text!r} is not a list of numbers; write it as X,Y or X,Y,Z") from None
    if not all(math.isfinite(v) and v == int(v) for v in vals):
        raise _BadInput(f"--{name} {text!r} must be integer cell indices")
    return tuple(int(v) for v in vals)


def _join_coordinates(argv: Sequence[str]) -> list[str]:
    """``--start -1,0`` -> ``--start=-1,0`` so that a negative coordinate reaches the range check."""
    out: list[str] = []
    it = iter(argv)
    for a in it:
        if a in ("--start", "--goal"):
            nxt = next(it, None)
            out.append(a if nxt is None else f"{a}={nxt}")
        else:
            out.append(a)
    return out


def main(argv: Sequence[str]) -> int:
    from protocol.mapfile import MapFileError, load_map
    from services.planner.api import PlanningError, plan

    as_json = "--json" in argv
    try:
        args = _parser().parse_args(_join_coordinates(argv))
        occ = load_map(args.map)
        start = _coords(args.start, "start")
        goal = _coords(args.goal, "goal")
        result = plan(occ, start, goal, method=args.method, smooth=args.smooth, k_g=args.k_g,
                      clock=time.perf_counter)
    except (_BadInput, MapFileError, PlanningError) as exc:
        message = " ".join(str(exc).split())
        print(f"plan: error: {message}", file=sys.stderr)
        if as_json:
            print(
                json.dumps(
                    {
                        "reached": False,
                        "path": [],
                        "length": None,
                        "method": None,
                        "planning_ms": 0.0,
                        "error": message,
                    }
                )
            )
        return EXIT_BAD_INPUT
    path = result.path.tolist()
    if as_json:
        out: dict[str, object] = {
            "reached": result.reached,
            "path": path,
            "length": result.length if result.reached else None,
            "method": result.method,
            "planning_ms": round(result.planning_ms, 3),
        }
        if not result.reached:
            out["error"] = result.reason
        print(json.dumps(out))
    elif result.reached:
        print(
            f"path found: {len(path)} waypoints, length {result.length:.4f} cells, method {result.method}, "
            f"{result.planning_ms:.1f} ms"
        )
        print(" ".join("(" + ",".join(f"{v:g}" for v in c) + ")" for c in path))
    else:
        print(f"no path: {result.reason}")
    return EXIT_OK if result.reached else EXIT_NO_PATH


def compile_main(argv: Sequence[str]) -> int:
    """``compile``: fill numba's cache with the named kernels (all by default)."""
    p = _Parser(prog="python -m services.planner compile",
                description="Compile the field's kernels into numba's on-disk cache (or load them from it).")
    p.add_argument("kernels", nargs="*", metavar="KERNEL", help="kernel names (default: every kernel)")
    p.add_argument("--parent", type=int, default=None, metavar="PID", help="exit when process PID exits")
    p.add_argument("--nice", type=int, default=0, metavar="N", help="add N to this process's niceness")
    try:
        args = p.parse_args(list(argv))
    except _BadInput as exc:
        print(f"compile: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.parent is not None:
        _exit_with(args.parent)
    if args.nice:
        import os

        os.nice(args.nice)
    from services.planner import _jit, _kernels, kernels

    space = kernels.compiled()
    unknown = [n for n in args.kernels if n not in space.__kernels__]
    if unknown:
        print(f"compile: error: unknown kernel {', '.join(unknown)}; the kernels are "
              f"{', '.join(space.__kernels__)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    names = list(args.kernels or space.__kernels__)
    _jit.restrict(space, _kernels, names)
    t0 = time.perf_counter()

    def report(name: str) -> None:
        nonlocal t0
        print(f"compiled {name} {time.perf_counter() - t0:.2f} s", flush=True)
        t0 = time.perf_counter()

    _jit.after_first_call = report
    kernels.warm_up()
    return EXIT_OK


def _exit_with(pid: int) -> None:
    """Exit this process (status 1) once ``pid`` is no longer its parent."""
    import os
    import threading

    def watch() -> None:
        while os.getppid() == pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
