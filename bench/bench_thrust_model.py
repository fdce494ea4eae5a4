"""How well the thrust model measures the current on ArduSub SITL.

    python bench/bench_thrust_model.py [--model services/estimator/models/ardusub_vectored.toml]
        [--conditions 0:0,0.3:0,0.3:90,0.3:225,0.5:0,0.5:90,0.5:225] [--phase 25] [--at 20] [--json OUT]

Boots one ArduSub SITL (``--model vectored``, sitl/process.py), switches to GUIDED, arms and
dives 2 m. For each condition ``SPEED:FROM_DEG`` it sets SIM_WIND_SPD [m/s] and SIM_WIND_DIR [deg,
where the current comes *from*] by PARAM_SET (SIM_WIND_T 1 is set at boot: the default altitude
law gives no current underwater) and flies two phases of ``--phase`` [s]: station
keeping (over-ground target 0) and 0.5 m/s north over ground. Every LOCAL_POSITION_NED sample
gives the estimate ``c_hat = v_ground(EKF) - v_water(model)`` (services/estimator/thrust_model.py
on SERVO_OUTPUT_RAW and ATTITUDE); the true current is ``-SPEED (cos FROM, sin FROM)``
(SIM_Aircraft::update_wind) and SIM_STATE (SERIAL1) gives the true velocity, so the error splits
into the EKF's part and the model's. Printed per phase: the error of the mean estimate over
``[--at, --at + 3]`` s of the phase, and of ``v_true - v_water(model)``. ``--replay JSON`` (a
``--json`` file of an earlier run) evaluates another ``--model`` on the recorded samples, no SITL.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_sitl_step import connect, finish

from services.estimator import thrust_model as tm
from services.estimator.calibrate import Link
from sitl import process

ROOT = Path(__file__).resolve().parents[1]
PHASES = (("hold", (0.0, 0.0, 0.0)), ("north 0.5", (0.5, 0.0, 0.0)))


def evaluate(rows: list[dict[str, object]], at: float) -> list[dict[str, object]]:
    """Per (condition, phase): the mean estimate over ``[at, at + 3]`` s of the phase and its errors."""
    out: list[dict[str, object]] = []
    rows = [r for r in rows if "phase" in r]  # not the dive
    keys = list(dict.fromkeys((r["speed"], r["from"], r["phase"]) for r in rows))
    for spd, frm, phase in keys:
        sel = [r for r in rows if (r["speed"], r["from"], r["phase"]) == (spd, frm, phase)
               and at <= float(r["t"]) <= at + 3.0]  # type: ignore[arg-type]
        if not sel:
            continue
        d = math.radians(float(frm))  # type: ignore[arg-type]
        c_true = np.array([-float(spd) * math.cos(d), -float(spd) * math.sin(d)])  # type: ignore[arg-type]
        ekf = np.array([r["ekf"] for r in sel])[:, :2]
        tru = np.array([r["true"] for r in sel])[:, :2]
        wat = np.array([r["water"] for r in sel])[:, :2]
        est = (ekf - wat).mean(axis=0)
        est_true = (tru - wat).mean(axis=0)
        out.append({"speed": spd, "from": frm, "phase": phase, "current": c_true.round(3).tolist(),
                    "estimate": est.round(3).tolist(), "error": float(np.linalg.norm(est - c_true)),
                    "error_true_velocity": float(np.linalg.norm(est_true - c_true)),
                    "ekf_minus_true": (ekf - tru).mean(axis=0).round(3).tolist(),
                    "ground": ekf.mean(axis=0).round(3).tolist(), "samples": len(sel)})
    return out


def report(results: list[dict[str, object]]) -> None:
    print("\n| current [m/s] | from [deg] | phase | true N, E [m/s] | estimate N, E [m/s] | error [m/s] "
          "| error with true v [m/s] | EKF - true v [m/s] |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        print(f"| {r['speed']} | {float(r['from']):.0f} | {r['phase']} | {r['current']} | {r['estimate']} "  # type: ignore[arg-type]
              f"| {float(r['error']):.3f} | {float(r['error_true_velocity']):.3f} | {r['ekf_minus_true']} |")  # type: ignore[arg-type]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=Path, default=ROOT / "services/estimator/models/ardusub_vectored.toml")
    ap.add_argument("--conditions", default="0:0,0.3:0,0.3:90,0.3:225,0.5:0,0.5:90,0.5:225")
    ap.add_argument("--phase", type=float, default=25.0, help="duration of each phase [s]")
    ap.add_argument("--at", type=float, default=20.0, help="evaluate this long into a phase [s]")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--replay", type=Path, help="evaluate the samples of an earlier --json run")
    ns = ap.parse_args()
    model = tm.load(str(ns.model))
    if ns.replay is not None:
        recorded = json.loads(ns.replay.read_text())["rows"]
        for r in recorded:
            r["water"] = tm.water_velocity(r["pwm"], r["att"], model).tolist()
        report(evaluate(recorded, ns.at))
        return 0
    conds = [tuple(float(x) for x in c.split(":")) for c in ns.conditions.split(",")]
    rows: list[dict[str, object]] = []
    results: list[dict[str, object]] = []
    # SIM_WIND_T 1: no altitude law. The default 0 scales the wind by sqrt(altitude / SIM_WIND_T_ALT),
    # clipped at 0 (AP_HAL_SITL/SITL_State.cpp): no current at all below the surface.
    with process.start(params={"FS_PILOT_INPUT": 0, "SIM_WIND_SPD": 0, "SIM_WIND_DIR": 0, "SIM_WIND_TURB": 0,
                     "SIM_WIND_T": 1}) as sitl:
        link, truth = connect(sitl)
        link.guided_and_arm()
        link.fly((0.0, 0.0, 0.5), 4.0)
        link.fly((0.0, 0.0, 0.0), 3.0)
        tag: dict[str, object] = {}
        t_phase = [0.0]

        def sample(lk: Link) -> None:
            if lk.pwm is None or lk.attitude is None or lk.velocity is None or truth.latest is None:
                return
            w = tm.water_velocity(lk.pwm[:6], lk.attitude, model)
            rows.append({**tag, "t": time.monotonic() - t_phase[0], "pwm": lk.pwm[:6], "att": lk.attitude,
                         "ekf": lk.velocity, "true": truth.latest[1:4], "water": w.tolist()})

        link.on_sample = sample
        for spd, frm in conds:
            link.set_param("SIM_WIND_SPD", spd)
            link.set_param("SIM_WIND_DIR", frm)
            got = tuple(link.get_param(n) for n in ("SIM_WIND_SPD", "SIM_WIND_DIR", "SIM_WIND_T"))
            print(f"SIM_WIND_SPD, _DIR, _T = {got}", flush=True)
            for phase, v in PHASES:
                tag = {"speed": spd, "from": frm, "phase": phase}
                t_phase[0] = time.monotonic()
                first = len(rows)
                link.fly(v, ns.phase)
                results.extend(evaluate(rows[first:], ns.at))
                if results:
                    print(json.dumps(results[-1]), flush=True)
        finish(link, truth)
    report(results)
    if ns.json:
        ns.json.write_text(json.dumps({"results": results, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
