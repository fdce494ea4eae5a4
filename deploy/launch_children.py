"""The launcher's command tables: the command line, working folder and order of every child
process of the stack (router, services, simulator or ArduSub SITL and its bridge, DVL client,
recorder). What each child is and why it runs so: docs/operating.md, "The launcher"; with
ArduSub SITL: docs/ardusub.md.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from deploy.make_secrets import DICTIONARY, fleet_vehicles, signing_key_for
from protocol.messages import DEFAULT_VELOCITY_SEMANTICS, VelocitySemantics
from protocol.scenario import Scenario, sim_depth
from sitl.process import SitlProcess
from sitl.setup import Setup

ROOT = Path(__file__).resolve().parent.parent
SECURE_CONFIG = ROOT / "deploy" / "zenohd-secure.json5"
#: the processes the launcher waits for before the scenario's goal (each has an account of its own)
SERVICES = ("planner", "estimator", "controller", "sim")


@dataclass(frozen=True, slots=True)
class ArdusubRun:
    """How to run the ArduSub SITL vehicle: the binary and what :func:`sitl.setup.prepare` wrote."""

    binary: Path
    setup: Setup
    speedup: float = 1.0
    start: tuple[float, ...] = ()  # the scenario's start: where the SITL's local (0, 0) lies in its frame
    dvl_port: int | None = None  # the simulated DVL A50's TCP port (--physics json), None: none
    ekf_origin: tuple[float, ...] | None = None  # --no-gps: the controller's --ekf-origin (LAT, LON[, ALT])

    def process(self, cmd: Sequence[str], log_path: Path) -> SitlProcess:
        """The SITL process of child ``ardusub`` (command ``cmd``), run in the setup's folder."""
        return SitlProcess(cmd, work_dir=self.setup.work_dir, instance=self.setup.instance, log_path=log_path)


def velocity_semantics(sc: Scenario, ardusub: ArdusubRun | None) -> VelocitySemantics:
    """What the vehicle's velocity setpoints mean: ArduSub's GUIDED velocities are over ground;
    the project's simulator follows the scenario's ``[vehicle] velocity_semantics`` (default
    :data:`protocol.messages.DEFAULT_VELOCITY_SEMANTICS`)."""
    if ardusub is not None:
        return VelocitySemantics.OVER_GROUND
    return VelocitySemantics(getattr(sc, "velocity_semantics", DEFAULT_VELOCITY_SEMANTICS))


def fleet_router_file(state_dir: Path) -> Path:
    """Where the launcher writes the router configuration of a fleet secrets folder."""
    return state_dir / "zenohd-fleet.json5"


def ardusub_depth(sc: Scenario) -> float | None:
    """[m] the depth a scenario is flown at on ArduSub SITL (the controller's ``--depth``): a 2D one's
    ``[sim] depth``, None in 3D (the path's own). ArduSub boots at the surface and re-zeroes its depth
    whenever its pressure sensor reads above zero, so a vehicle held there climbs (docs/ardusub.md)."""
    return sim_depth(sc) if sc.ndim == 2 else None


def child_commands(sc: Scenario, *, endpoint: str, vehicle: str, mavlink_port: int,
                   listen: str | None, state_dir: Path,
                   secrets: Path | None = None,
                   ardusub: ArdusubRun | None = None,
                   vehicle_config: Path | None = None,
                   tlog: Path | None = None,
                   gcs: Sequence[str] = ()) -> list[tuple[str, list[str]]]:
    """The command line of every process of the stack (router first when ``listen``).

    With ``ardusub`` the vehicle is the ArduSub SITL binary (child ``ardusub``, to be run in
    ``ardusub.setup.work_dir``) plus its truth bridge (child ``sim``); the planner reads the
    derived scenario, and the controller runs ``--velocity-semantics over_ground``: ArduSub's
    GUIDED velocity loop is over ground and absorbs the current itself, so the controller sends
    the feasible over-ground velocity along the path (not v_d - v_cur, which would compensate
    twice) and keeps the paper's v_plan for feasibility and the Setpoint record; a 2D scenario is
    flown at its ``[sim] depth`` (``--depth``: ArduSub, booted at the surface, re-zeroes its depth
    whenever its pressure sensor reads above zero, and a vehicle held there climbs out of the water).

    With ``secrets`` (a folder made by ``python -m deploy.make_secrets``) the router
    authenticates and enforces access control (deploy/zenohd-secure.json5) and the vehicle link
    is signed; each child's credentials are passed in its environment
    (:func:`deploy.launch_secrets.child_env`). A fleet folder (``make_secrets --vehicle ID ...``)
    gives the router the fleet's per-vehicle access control (:func:`fleet_router_file`, written in
    ``state_dir``), and this vehicle's accounts (``ID-planner``, ...) and signing key to its processes.

    With ``vehicle_config`` every service and the simulator also get ``--config FILE``; the
    options given here come after it on their command lines and win.

    With ``tlog`` the controller keeps the MAVLink link in that ``.tlog`` file (``--tlog``).

    A scenario whose ``[sim] dvl_port`` is a port (not 0) also gets the DVL client (child ``dvl``,
    ``services.dvl``) on the simulator's DVL A50.

    ``gcs``: more MAVLink endpoints of the simulator for a ground station (``--gcs``); not with
    ``ardusub``, whose ground-station port is its SERIAL2 (:func:`pilot_port`).
    """
    py = [sys.executable, "-m"]
    sign = ["--signing-key", str(signing_key_for(secrets, vehicle))] if secrets else []
    z = [*(["--config", str(vehicle_config)] if vehicle_config is not None else []),
         "--vehicle", vehicle, "--connect", endpoint]
    assert sc.path is not None
    scen = str(sc.path)
    if ardusub is not None:
        if secrets is not None:
            raise ValueError("--secrets with --sitl ardusub: MAVLink signing of the SITL is not set up "
                             "by the launcher")
        if gcs:
            raise ValueError("--gcs with --sitl ardusub: the SITL's ground-station port is its SERIAL2 "
                             f"(tcp:127.0.0.1:{pilot_port(ardusub.setup)})")
        scen = str(ardusub.setup.scenario)
    depth = ardusub_depth(sc) if ardusub is not None else None
    cmds: list[tuple[str, list[str]]] = []
    if listen:
        if secrets is None:
            secure = []
        elif fleet_vehicles(secrets):
            secure = ["--config", str(fleet_router_file(state_dir))]
        else:
            secure = ["--config", str(SECURE_CONFIG), "--usrpwd-dictionary", str(secrets / DICTIONARY)]
        cmds.append(("router", py + ["deploy.router", "--listen", listen, *secure]))
    cmds += [
        ("planner", py + ["services.planner", "--scenario", scen, "--state-file",
                          str(state_dir / "planner-state.json"), *z]),
        # the estimator must know what the vehicle's setpoint means (over ground: the command says
        # nothing about the water; the current comes from the DVL or the motor outputs)
        ("estimator", py + ["services.estimator", "--tau", str(sc.time_constant), "--semantics",
                            velocity_semantics(sc, ardusub), "--ndim", str(sc.ndim), *z]),
        ("controller", py + ["services.controller", "--mavlink", f"udpin:127.0.0.1:{mavlink_port}",
                             "--max-speed", str(sc.max_speed),
                             "--velocity-semantics", velocity_semantics(sc, ardusub),
                             *([] if sc.compensation else ["--no-compensation"]),
                             *(["--tlog", str(tlog)] if tlog is not None else []),
                             *(["--ekf-origin", ",".join(f"{x:.7f}" for x in ardusub.ekf_origin)]
                               if ardusub is not None and ardusub.ekf_origin is not None else []),
                             *(["--depth", f"{depth:g}"] if depth is not None else []),
                             *sign, *z]),
    ]
    if ardusub is None:
        cmds.append(("sim", py + ["sim", "--scenario", scen, "--mavlink", f"udpout:127.0.0.1:{mavlink_port}",
                                  *[a for url in gcs for a in ("--gcs", url)], *sign, *z]))
        dvl_port = scenario_dvl_port(sc)
        if dvl_port is not None:
            # the simulator's DVL A50 (docs/dvl.md): its client publishes Dvl for the estimator
            cmds.append(("dvl", py + ["services.dvl", "--host", "127.0.0.1", "--port", str(dvl_port), *z]))
        return cmds
    su = ardusub.setup
    firmware = ("ardusub", su.command(ardusub.binary, serial0_udp_port=mavlink_port, speedup=ardusub.speedup))
    if su.physics == "json":  # the physics first: it listens before the firmware sends its first frame
        dvl = [] if ardusub.dvl_port is None else ["--dvl-port", str(ardusub.dvl_port)]
        cmds.append(("sim", py + ["sim.json_physics", "--scenario", scen, "--instance", str(su.instance),
                                  "--current-origin", ",".join(f"{x:g}" for x in ardusub.start), *dvl, *z]))
        cmds.append(firmware)
        if ardusub.dvl_port is not None:  # after the firmware: its SERIAL1 listens by then
            # --no-gps: the DVL client feeds EKF3 on SERIAL1 (no truth bridge on this path), docs/dvl.md
            feed = ["--mavlink", f"tcp:127.0.0.1:{su.serial1}"] if su.no_gps else []
            cmds.append(("dvl", py + ["services.dvl", "--host", "127.0.0.1", "--port", str(ardusub.dvl_port),
                                      *feed, *z]))
        return cmds
    cmds.append(firmware)
    cmds.append(("sim", py + ["sitl.truth", "--scenario", scen, "--sitl", f"tcp:127.0.0.1:{su.serial1}",
                              "--home", f"{su.home[0]},{su.home[1]}", *z]))
    return cmds


def record_command(record: Path, *, endpoint: str, vehicle: str, scenario: Path,
                   vehicle_config: Path | None = None) -> tuple[str, list[str]]:
    """Child ``record``: ``uuv record`` of every key of the vehicle into ``record`` (``--record``),
    with the scenario the stack flies (the derived one with ArduSub SITL)."""
    return ("record", [sys.executable, "-m", "deploy.cli", "record", str(record.resolve()),
                       *(["--config", str(vehicle_config)] if vehicle_config is not None else []),
                       "--connect", endpoint, "--vehicle", vehicle, "--timeout", "60",
                       "--scenario", str(scenario)])


def forecast_command(scenario: Path, *, endpoint: str, vehicle: str, every: float = 10.0,
                     vehicle_config: Path | None = None) -> tuple[str, list[str]]:
    """Child ``forecast`` (``--forecast``): the scenario's own ``[current]`` sampled on its map, put as a
    CurrentField (source ``forecast``) every ``every`` seconds (``python -m deploy.current_field``), so that
    time / energy goals are planned in the current the vehicle meets."""
    return ("forecast", [sys.executable, "-m", "deploy.current_field", "--model", str(scenario),
                         *(["--config", str(vehicle_config)] if vehicle_config is not None else []),
                         "--connect", endpoint, "--vehicle", vehicle, "--timeout", "60",
                         "--every", f"{every:g}", "--source", "forecast", "--id", "forecast"])


def scenario_dvl_port(sc: Scenario) -> int | None:
    """The scenario's ``[sim] dvl_port`` when it is a port the launcher can hand the DVL client (not 0)."""
    p = (sc.raw.get("sim") or {}).get("dvl_port")
    return p if isinstance(p, int) and not isinstance(p, bool) and 0 < p <= 65535 else None


def pilot_port(setup: Setup) -> int:
    """The TCP port on 127.0.0.1 where a ground station connects to the ArduSub SITL: SERIAL2
    (SERIAL0 is the controller's UDP link, SERIAL1 the truth bridge's)."""
    return setup.serial2


def tlog_beside(record: Path | None) -> Path | None:
    """Where ``--record FILE.mcap`` keeps the MAVLink link: ``FILE.tlog`` beside it."""
    return None if record is None else record.resolve().with_suffix(".tlog")


def child_cwd(name: str, ardusub: ArdusubRun | None) -> Path:
    """Where child ``name`` runs: the SITL in its own folder (eeprom.bin, logs/), the rest in ROOT."""
    return ardusub.setup.work_dir if ardusub is not None and name == "ardusub" else ROOT
