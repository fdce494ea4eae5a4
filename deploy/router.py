"""A Zenoh router opened through the eclipse-zenoh wheel, for machines without ``zenohd``.

    python -m deploy.router [--config deploy/zenohd.json5] [--listen ENDPOINT]

The configuration is a zenohd-style json5 file (the same file works for ``zenohd -c``);
``--listen`` replaces its listen endpoints (tests use it to pick a free port). Runs until
SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import zenoh

from protocol.bus import configure_logging, stop_on_signals

DEFAULT_CONFIG = Path(__file__).with_name("zenohd.json5")
log = logging.getLogger("deploy.router")


def router_config(config: Path, listen: list[str] | None) -> zenoh.Config:
    conf = zenoh.Config.from_file(str(config))
    conf.insert_json5("mode", json.dumps("router"))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    return conf


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m deploy.router", description=__doc__.split("\n")[0])
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="zenohd json5 file")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="listen endpoint, replaces the file's (repeatable)")
    p.add_argument("--log-level", default="INFO")
    ns = p.parse_args(argv)
    configure_logging("router", ns.log_level)
    if not ns.config.is_file():
        print(f"router: config file {ns.config} does not exist", file=sys.stderr)
        return 2
    try:
        conf = router_config(ns.config, ns.listen)
    except (zenoh.ZError, ValueError) as exc:
        print(f"router: bad config {ns.config}: {exc}", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        print(f"router: cannot open: {exc}", file=sys.stderr)
        return 1
    with session:
        log.info("router %s listening on %s", session.zid(),
                 conf.get_json("listen/endpoints"))
        print("router ready", flush=True)
        while not stop.wait(0.5):
            pass
    log.info("router stopped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
