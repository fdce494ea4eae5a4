"""ArduSub SITL on the project's physics (``--physics json``) against SITL's own (``--physics sitl``).

    python bench/bench_json_physics.py [--physics json,sitl] [--scenario FILE] [--json OUT] [--realtime PRIO]

1. The physics alone: the frames per second one core steps :class:`sim.json_fdm.FdmCore` (decode, the
   6-DOF step, the JSON answer; no socket), against the 400 Hz it must hold.
2. Per physics, the demo mission in still water (the scenario's ``[current]`` speed set to 0) with
   ``python -m deploy.launch --sitl ardusub --physics P --exit-on-arrival`` (``$ARDUSUB_SITL``): the
   arrival time and the summary's (EKF) cross-track, and the true cross-track (every Truth sample
   against the goal's plan in force, recorded here on the launcher's router); for ``json`` the loop's
   timing the physics writes when it stops (frames per second, the wall seconds that held 99 % of the
   frame rate, worst gap between two frames, answers later than one frame period, its CPU per wall
   second).

docs/ardusub.md, "The physics backend", has the numbers measured with it.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol import keys
from protocol.bus import BusConfig, open_session, subscribe_decoded
from protocol.messages import Plan, Truth
from protocol.net import free_port
from protocol.scenario import load_scenario
from services.geometry import polyline_distance
from sim import hydro
from sim import json_fdm as jf
from sim import rigid_body as rb
from sim.currents import Uniform
from sim.physics import ObstacleMap
from sitl.frame import to_toml

ROOT = Path(__file__).resolve().parents[1]
GOAL_ID = "scenario-goal"


def core_rate(frames: int = 8000) -> dict[str, float]:
    """Frames per CPU second of the physics core on this machine (one core, no IO)."""
    import numpy as np

    core = jf.FdmCore(body=rb.Body(), current=Uniform(2, np.array([0.3, 0.1])),
                      grid=ObstacleMap(np.zeros((40, 40)), 1.0), ndim=2, start=(5.0, 5.0, 0.0))
    core.engage()
    pwm = hydro.pwm_from_outputs(hydro.mix_vectored(0.2, 0.1, 0.0)) + (1500,) * 10
    packets = [jf.encode_servo(jf.ServoFrame(400, n, pwm)) for n in range(1, frames + 1)]
    t0 = time.process_time()  # CPU time: the other processes of a shared machine do not count
    for p in packets:
        core.on_frame(jf.decode_servo(p))
    dt = time.process_time() - t0
    return {"frames_per_s": frames / dt, "us_per_frame": dt / frames * 1e6,
            "share_of_a_core_at_400hz": 400 * dt / frames}


def still_water(scenario: Path, out: Path) -> Path:
    raw = copy.deepcopy(load_scenario(scenario).raw)
    raw.setdefault("current", {})["speed"] = 0.0
    m = raw.get("map") or {}
    if isinstance(m.get("file"), str) and not Path(m["file"]).is_absolute():
        m["file"] = str((scenario.parent / m["file"]).resolve())
    out.write_text(to_toml(raw), encoding="utf-8")
    return out


def fly(physics: str, scenario: Path, log_dir: Path, timeout: float = 300.0,
        realtime: int | None = None) -> dict[str, Any]:
    port = free_port()
    cmd = [sys.executable, "-m", "deploy.launch", "--port", str(port), "--scenario", str(scenario), "--sitl",
           "ardusub", "--physics", physics, "--exit-on-arrival", "--timeout", str(timeout - 30),
           "--log-dir", str(log_dir), *(["--realtime", str(realtime)] if realtime is not None else [])]
    lines: list[str] = []
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
    reader.start()
    lock = threading.Lock()
    plan: list[Plan] = []
    worst = [0.0]
    samples = [0]

    def on_plan(p: Plan) -> None:
        if p.goal_id == GOAL_ID:
            plan[:] = [p]

    def on_truth(t: Truth) -> None:
        if plan:
            worst[0] = max(worst[0], polyline_distance(t.position, plan[0].waypoints))
            samples[0] += 1

    deadline = time.monotonic() + timeout
    while not any("started planner" in ln for ln in list(lines)) and proc.poll() is None:
        if time.monotonic() > deadline:
            break
        time.sleep(0.1)
    try:
        if proc.poll() is None:
            with open_session(BusConfig(connect=(f"tcp/127.0.0.1:{port}",))) as session:
                v = keys.DEFAULT_VEHICLE
                subs = [subscribe_decoded(session, keys.plan(v), Plan, on_plan, lock=lock),
                        subscribe_decoded(session, keys.truth(v), Truth, on_truth, lock=lock)]
                try:
                    proc.wait(timeout=max(1.0, deadline - time.monotonic()))
                finally:
                    for s in subs:
                        s.undeclare()
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=20)
        reader.join(timeout=5)
    out = "".join(lines)

    def num(pattern: str) -> float:
        m = re.search(pattern, out)
        return float(m.group(1)) if m else math.nan

    coll = re.search(r"\n  collision\s+(yes|no)", out)
    r: dict[str, Any] = {"physics": physics, "rc": proc.returncode,
                         "arrived": f"goal_reached: goal {GOAL_ID}" in out,
                         "collision": None if coll is None else coll.group(1) == "yes",
                         "time_s": num(r"time\s+([\d.]+) s"),
                         "ekf_cross_track_m": num(r"max cross-track\s+([\d.]+) m"),
                         "true_cross_track_m": worst[0], "truth_samples": samples[0],
                         "travelled_m": num(r"travelled length\s+([\d.]+) m")}
    sim_log = (log_dir / "sim.log").read_text(errors="replace") if (log_dir / "sim.log").is_file() else ""
    m = re.search(r"timing: (\{.*\})", sim_log)
    if m:
        t = json.loads(m.group(1))
        t["cpu_share"] = t["cpu_s"] / t["wall_s"] if t["wall_s"] else math.nan
        r["timing"] = t
    if proc.returncode != 0:
        r["tail"] = out[-1500:]
    return r


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--physics", default="json,sitl")
    p.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "demo.toml")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--realtime", type=int, default=None, metavar="PRIO",
                   help="deploy.launch --realtime PRIO: the firmware and the physics on SCHED_FIFO")
    ns = p.parse_args()
    res: dict[str, Any] = {"core": core_rate()}
    c = res["core"]
    print(f"physics core: {c['frames_per_s']:.0f} frames/s ({c['us_per_frame']:.0f} us a frame, "
          f"{100 * c['share_of_a_core_at_400hz']:.1f} % of a core at 400 Hz)", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench-json-") as tmp:
        scen = still_water(ns.scenario, Path(tmp) / f"{ns.scenario.stem}-still.toml")
        for phys in ns.physics.split(","):
            log_dir = Path(tmp) / phys
            r = fly(phys, scen, log_dir, realtime=ns.realtime)
            res[phys] = r
            print(f"{phys}: arrived {r['arrived']} in {r['time_s']:.2f} s, collision {r['collision']}, "
                  f"cross-track EKF {r['ekf_cross_track_m']:.3f} m, true {r['true_cross_track_m']:.3f} m "
                  f"({r['truth_samples']} truth samples), travelled {r['travelled_m']:.2f} m", flush=True)
            if "timing" in r:
                t = r["timing"]
                print(f"  json physics loop: {t['steps_per_s']:.1f} frames/s at {t['frame_rate_hz']} Hz, "
                      f"sim/wall {t['realtime']:.4f}, {t['seconds_held']} of {t['seconds']} wall seconds "
                      f"with >= 99 % of the frames ({100 * t['held']:.1f} %; the worst "
                      f"{t['worst_second_frames']}), worst gap {1000 * t['worst_gap_s']:.1f} ms, "
                      f"{100 * t['answered_on_time']:.2f} % answered within a frame (mean "
                      f"{1e6 * t['answer_mean_s']:.0f} us, max {1000 * t['answer_max_s']:.1f} ms), "
                      f"CPU {100 * t['cpu_share']:.1f} % of a core", flush=True)
            if r["rc"] != 0:
                print(r.get("tail", ""), flush=True)
    if ns.json is not None:
        ns.json.write_text(json.dumps(res, indent=1), encoding="utf-8")
    return 0 if all(res[k]["arrived"] for k in ns.physics.split(",")) else 1


if __name__ == "__main__":
    sys.exit(main())
