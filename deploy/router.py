"""A Zenoh router opened through the eclipse-zenoh wheel, for machines without ``zenohd``.

    python -m deploy.router [--config deploy/zenohd.json5] [--listen ENDPOINT]
                            [--connect ENDPOINT] [--usrpwd-dictionary FILE]

The configuration is a zenohd-style json5 file (the same file works for ``zenohd -c``);
``--listen`` replaces its listen endpoints (tests use it to pick a free port), ``--connect``
its connect endpoints (another router to dial: a vehicle's router dials the shore router,
docs/deployment.md). The user/password
dictionary of an authenticating router (``transport/auth/usrpwd/dictionary_file``) is taken from
``--usrpwd-dictionary``, else from the environment variable ``UUV_ZENOH_DICTIONARY``, else from
the file. Relative file paths in the config (the dictionary; TLS ``root_ca_certificate``,
``listen_private_key``, ``listen_certificate``) are resolved against the config file's folder.
Runs until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path

import zenoh

from protocol.logs import configure_logging
from protocol.signals import stop_on_signals

DEFAULT_CONFIG = Path(__file__).with_name("zenohd.json5")
DICTIONARY_ENV = "UUV_ZENOH_DICTIONARY"
_DICTIONARY_KEY = "transport/auth/usrpwd/dictionary_file"
log = logging.getLogger("deploy.router")


#: Config entries holding file paths, resolved against the config file's folder when relative.
_PATH_KEYS = (_DICTIONARY_KEY, "transport/link/tls/root_ca_certificate",
              "transport/link/tls/listen_private_key", "transport/link/tls/listen_certificate")


def _configured_path(conf: zenoh.Config, key: str) -> str | None:
    try:
        value = json.loads(conf.get_json(key))
    except (zenoh.ZError, ValueError):
        return None
    return value if isinstance(value, str) and value else None


def router_config(config: Path, listen: list[str] | None,
                  dictionary: Path | None = None, connect: list[str] | None = None) -> zenoh.Config:
    conf = zenoh.Config.from_file(str(config))
    conf.insert_json5("mode", json.dumps("router"))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    if dictionary is None and os.environ.get(DICTIONARY_ENV):
        dictionary = Path(os.environ[DICTIONARY_ENV])
    for key in _PATH_KEYS:
        configured = _configured_path(conf, key)
        if configured is not None and not Path(configured).is_absolute():
            resolved = config.resolve().parent / configured
            if key == _DICTIONARY_KEY and dictionary is None:
                dictionary = resolved
            elif key != _DICTIONARY_KEY:
                conf.insert_json5(key, json.dumps(str(resolved)))
    if dictionary is not None:
        if not dictionary.is_file():
            raise ValueError(f"usrpwd dictionary {dictionary} does not exist "
                             "(make one with: python -m deploy.make_secrets DIR)")
        conf.insert_json5(_DICTIONARY_KEY, json.dumps(str(dictionary)))
    return conf


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m deploy.router", description=__doc__.split("\n")[0])
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="zenohd json5 file")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="listen endpoint, replaces the file's (repeatable)")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="router to dial, replaces the file's connect endpoints (repeatable)")
    p.add_argument("--usrpwd-dictionary", type=Path, default=None, metavar="FILE",
                   help=f"user:password dictionary of an authenticating router (or set {DICTIONARY_ENV})")
    p.add_argument("--log-level", default="INFO")
    p.add_argument("--log-json", action="store_true", help="log one JSON object per line on stderr")
    ns = p.parse_args(argv)
    configure_logging("router", ns.log_level, json=ns.log_json)
    if not ns.config.is_file():
        print(f"router: config file {ns.config} does not exist", file=sys.stderr)
        return 2
    try:
        conf = router_config(ns.config, ns.listen, ns.usrpwd_dictionary, ns.connect)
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
        log.info("router %s listening on %s%s", session.zid(), conf.get_json("listen/endpoints"),
                 f", dialing {ns.connect}" if ns.connect else "")
        print("router ready", flush=True)
        while not stop.wait(0.5):
            pass
    log.info("router stopped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
