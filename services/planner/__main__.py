"""``python -m services.planner``: the offline ``plan`` command, or (no subcommand) the planner service."""

from __future__ import annotations

import sys


def _dispatch(argv: list[str]) -> int:
    if argv and argv[0] == "plan":
        from services.planner import cli

        return cli.main(argv[1:])
    from protocol.bus import stop_on_signals
    from services.planner import service  # the Zenoh service adapter

    config = service.parse_args(argv)
    return service.main(config, stop_on_signals())


def cli(argv: list[str] | None = None) -> int:
    """The ``uuv-planner`` console script."""
    return _dispatch(sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(cli())
