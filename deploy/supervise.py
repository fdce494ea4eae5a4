"""Run the stack under supervisord with ``deploy/supervisord.conf``.

    python -m deploy.supervise [--sim] [--env FILE] [-- supervisord options]

Fills in every ``UUV_*`` variable the configuration uses that is not already set (defaults:
this interpreter, vehicle ``uuv1``, router on ``tcp/127.0.0.1:7447``, ``scenarios/demo.toml``,
MAVLink on UDP 14550, state/log/run folders under ``$XDG_STATE_HOME/uuv`` or ``~/.local/state/uuv``),
optionally from an env file of ``KEY=VALUE`` lines, creates the folders and replaces itself
with ``supervisord -n -c deploy/supervisord.conf``. ``--sim`` also runs the simulator (SITL).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CONF = HERE / "supervisord.conf"
ROOT = HERE.parent


def defaults(sim: bool) -> dict[str, str]:
    state = Path(os.environ.get("XDG_STATE_HOME", Path.home() / ".local" / "state")) / "uuv"
    endpoint = "tcp/127.0.0.1:7447"
    return {
        "UUV_PYTHON": sys.executable,
        "UUV_VEHICLE": "uuv1",
        "UUV_ROUTER_CONFIG": str(HERE / "zenohd.json5"),
        "UUV_ROUTER_LISTEN": endpoint,
        "UUV_CONNECT": endpoint,
        "UUV_SCENARIO": str(ROOT / "scenarios" / "demo.toml"),
        "UUV_MAVLINK_CONTROLLER": "udpin:127.0.0.1:14550",
        "UUV_MAVLINK_SIM": "udpout:127.0.0.1:14550",
        "UUV_SIM_AUTOSTART": "true" if sim else "false",
        "UUV_STATE_DIR": str(state),
        "UUV_LOG_DIR": str(state / "log"),
        "UUV_RUN_DIR": str(state / "run"),
        "UUV_PLANNER_CREDENTIALS": "",
        "UUV_ESTIMATOR_CREDENTIALS": "",
        "UUV_CONTROLLER_CREDENTIALS": "",
        "UUV_SIM_CREDENTIALS": "",
    }


def read_env_file(path: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if "=" not in line:
            raise ValueError(f"{path}:{n}: expected KEY=VALUE")
        k, v = line.split("=", 1)
        out[k.strip()] = v.strip().strip('"')
    return out


def environment(sim: bool, env_file: Path | None, base: dict[str, str]) -> dict[str, str]:
    """``base`` (the process environment) over the env file over the defaults."""
    env = defaults(sim)
    if env_file is not None:
        env.update(read_env_file(env_file))
    env.update(base)
    return env


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m deploy.supervise", description=__doc__.split("\n")[0])
    p.add_argument("--sim", action="store_true", help="also run the simulator (SITL)")
    p.add_argument("--env", type=Path, default=None, help="file of KEY=VALUE lines")
    p.add_argument("rest", nargs=argparse.REMAINDER, help="options passed on to supervisord")
    ns = p.parse_args(argv)
    try:
        env = environment(ns.sim, ns.env, dict(os.environ))
    except (OSError, ValueError) as exc:
        print(f"supervise: {exc}", file=sys.stderr)
        return 2
    for key in ("UUV_STATE_DIR", "UUV_LOG_DIR", "UUV_RUN_DIR"):
        Path(env[key]).mkdir(parents=True, exist_ok=True)
    rest = [a for a in ns.rest if a != "--"]
    os.execve(sys.executable, [sys.executable, "-m", "supervisor.supervisord", "-n", "-c", str(CONF),
                               *rest], env)
    return 0  # not reached


if __name__ == "__main__":
    raise SystemExit(main())
