"""What ArduSub's EKF3 reports, and what the controller does, during a 10 s bottom-lock gap of the DVL
with GPS off: the demo mission on ArduSub SITL on the project's physics (``deploy.launch --sitl ardusub
--physics json --no-gps``), the simulated A50 without lock for ``--gap`` [s] of sim time from
``--at`` (``[sim] dvl_lock_loss``), or with ``--fault cut`` its TCP link cut for as long
(``[sim] dvl_link_cut``). Every 0.2 s it reads the controller's ``details.nav_quality``
(the EKF_STATUS_REPORT's horizontal position ratio and flags) and prints the ratio's course, the flags
seen, the events (``dvl``, the navigation-quality Notices, any override: ArduSub's EKF failsafe), the
EKF's error against the truth, and whether the goal was reached. Measured numbers: docs/faults.md,
"Navigation quality". Needs ``$ARDUSUB_SITL``.

    python bench/bench_dvl_gap.py [--fault lock|cut] [--at 35] [--gap 10]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.support import nogps
from bench.support.harness import ROOT, ardusub_binary, query_status
from protocol import keys
from protocol.bus import subscribe_decoded
from protocol.messages import Event, NavState, Truth

VEHICLE = "gap1"


def scenario(tmp: Path, at: float, gap: float, fault: str = "lock") -> Path:
    """The demo scenario with the lock gap (or the link cut), its map path made absolute."""
    text = (ROOT / "scenarios" / "demo.toml").read_text()
    text = text.replace('file = "../maps/demo.npy"', f'file = "{ROOT / "maps" / "demo.npy"}"')
    key = {"lock": "dvl_lock_loss", "cut": "dvl_link_cut"}[fault]
    text = text.replace("[sim]\n", f"[sim]\n{key} = [[{at}, {at + gap}]]\n")
    p = tmp / "demo-gap.toml"
    p.write_text(text)
    return p


@dataclass
class Flight:
    """What one flight with a DVL fault showed: the launcher's exit code and output, the events, the
    controller's ``details.nav_quality`` every 0.2 s as (UNIX time, sim time, nav_quality, mode), the
    navigation and the truth."""

    rc: int | None
    out: str
    events: list[Event] = field(default_factory=list)
    samples: list[tuple[float, float, dict[str, object], str]] = field(default_factory=list)
    navs: list[NavState] = field(default_factory=list)
    truths: list[Truth] = field(default_factory=list)

    def wall_of(self, sim_t: float) -> float | None:
        """The UNIX time at which the physics' clock read ``sim_t`` (from its Truth), or None."""
        t = next((tr for tr in self.truths if tr.sim_time >= sim_t), None)
        return None if t is None else t.stamp - (t.sim_time - sim_t)


def fly(tmp: Path, fault: str = "lock", at: float = 35.0, gap: float = 10.0) -> Flight:
    """The demo mission with the fault from ``at`` for ``gap`` [s of sim time]; logs in ``tmp``."""
    lock = threading.Lock()
    f = Flight(rc=None, out="")
    opts = ("--exit-on-arrival", "--timeout", "240")
    with nogps.launched(VEHICLE, scenario(tmp, at, gap, fault), tmp, opts, router_timeout=30.0,
                        grace=15.0) as stack:
        s = stack.session
        stack.subs += [subscribe_decoded(s, keys.event(VEHICLE), Event, f.events.append, lock=lock),
                       subscribe_decoded(s, keys.nav(VEHICLE), NavState, f.navs.append, lock=lock),
                       subscribe_decoded(s, keys.truth(VEHICLE), Truth, f.truths.append, lock=lock)]
        while stack.proc.poll() is None:
            st = query_status(s, VEHICLE, "controller", timeout=1.0)
            with lock:
                sim_t = f.truths[-1].sim_time if f.truths else math.nan
                mode = f.navs[-1].mode if f.navs else "?"
            if st is not None and isinstance(st.details.get("nav_quality"), dict):
                f.samples.append((time.time(), sim_t, st.details["nav_quality"], mode))
            time.sleep(0.2)  # the sampling period
        f.rc = stack.proc.returncode
    f.out = (tmp / "launch.out").read_text(errors="replace")
    return f


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fault", choices=("lock", "cut"), default="lock", help="lock gap or link cut")
    ap.add_argument("--at", type=float, default=35.0, help="gap start [s of sim time]")
    ap.add_argument("--gap", type=float, default=10.0, help="gap length [s]")
    ns = ap.parse_args(argv)
    if ardusub_binary() is None:
        print("bench_dvl_gap: $ARDUSUB_SITL is not set", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="bench-dvl-gap-") as d:
        f = fly(Path(d), ns.fault, ns.at, ns.gap)
    gap = [x for x in f.samples if ns.at <= x[1] <= ns.at + ns.gap + 15.0]
    ratios = [(round(x[1], 1), x[2].get("pos_horiz_ratio"), x[2].get("flags"), x[2].get("state"), x[3])
              for x in gap]
    print(f"launcher rc {f.rc}; goal reached: {'goal_reached: goal scenario-goal' in f.out}")
    print("sim t, pos_horiz ratio, flags, nav_quality, mode (from the gap's start to 15 s after its end):")
    for r in ratios[::2]:
        print("  ", r)
    finite = [r[1] for r in ratios if isinstance(r[1], (int, float))]
    print(f"max ratio in/after the gap {max(finite) if finite else None}; "
          f"flags seen {sorted({r[2] for r in ratios if r[2] is not None})}")
    for e in f.events:
        if e.kind in ("dvl", "failsafe", "warning", "override", "autopilot", "goal_reached"):
            print(f"  event {e.kind:9s} {e.level:7s} {e.message[:110]}")
    if f.navs and f.truths:
        err, _ = nogps.ekf_error(f.navs[-1], f.truths)
        print(f"EKF horizontal error against the truth at the end: {err:.3f} m")
    return 0 if f.rc == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
