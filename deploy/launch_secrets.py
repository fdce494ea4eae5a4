"""The launcher's secure stack: the check of a ``deploy.make_secrets`` folder, each child's
credentials in its environment, the fleet router's configuration file.
What the secure stack is: docs/security.md."""

from __future__ import annotations

import os
from pathlib import Path

from deploy.launch_children import SERVICES, fleet_router_file
from deploy.make_secrets import (
    CREDENTIALS_SUFFIX,
    Secrets,
    account_for,
    fleet_vehicles,
    signing_key_for,
    write_fleet_router_config,
)
from protocol import keys
from protocol.bus import CREDENTIALS_FILE_ENV


def credentials_file(secrets: Path, vehicle: str, role: str) -> Path:
    """The credentials file of ``role``'s account of ``vehicle`` in ``secrets``."""
    return secrets / f"{account_for(secrets, vehicle, role)}{CREDENTIALS_SUFFIX}"


def check_secrets(secrets: Path, vehicle: str) -> None:
    """Raise ValueError unless ``secrets`` holds this vehicle's accounts."""
    fleet = fleet_vehicles(secrets)
    if fleet and vehicle not in fleet:
        raise ValueError(f"--secrets {secrets} holds the accounts of {', '.join(fleet)}, not of --vehicle "
                         f"{vehicle}; add it with python -m deploy.make_secrets DIR --vehicle {vehicle} ...")
    missing = [a for a in (*SERVICES, "operator") if not credentials_file(secrets, vehicle, a).is_file()]
    if missing:
        raise ValueError(f"--secrets {secrets}: no credentials for {', '.join(missing)}; "
                         "make the folder with python -m deploy.make_secrets DIR")
    key = signing_key_for(secrets, vehicle)
    if not key.is_file():
        raise ValueError(f"--secrets {secrets}: no MAVLink signing key {key.name}; "
                         "make the folder with python -m deploy.make_secrets DIR")


def child_env(name: str, secrets: Path | None, vehicle: str = keys.DEFAULT_VEHICLE) -> dict[str, str]:
    """A child's environment: its own credentials file, never a password on the command line."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    if secrets is not None and name != "router":
        # the recorder only watches; the forecast publisher (--forecast) is an operator's tool
        role = {"record": "viewer", "forecast": "operator"}.get(name, name)
        env[CREDENTIALS_FILE_ENV] = str(credentials_file(secrets, vehicle, role))
    return env


def write_fleet_router_file(secrets: Path, state_dir: Path) -> None:
    """A fleet folder (``make_secrets --vehicle ID ...``): write the router's configuration with the
    fleet's per-vehicle access control to :func:`fleet_router_file`; nothing for a one-vehicle folder."""
    fleet = fleet_vehicles(secrets)
    if fleet:
        write_fleet_router_config(Secrets(secrets, {}, fleet), fleet_router_file(state_dir))
