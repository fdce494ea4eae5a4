"""``python -m services.planner``: the offline ``plan`` and ``compile`` commands, or (no subcommand) the
planner service."""

from __future__ import annotations

import sys


def _dispatch(argv: list[str]) -> int:
    if argv and argv[0] == "plan":
        from services.planner import cli

        return cli.main(argv[1:])
    if argv and argv[0] == "compile":
        from services.planner import cli

        return cli.compile_main(argv[1:])
    from protocol.bus import run_cli
    from services.planner import service  # the Zenoh service adapter

    return run_cli(service.SERVICE, service.parse_cli, service.main, argv)


def cli(argv: list[str] | None = None) -> int:
    """The ``uuv-planner`` console script."""
    return _dispatch(sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(cli())
