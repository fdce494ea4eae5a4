"""``python -m services.planner``: the offline ``plan`` command, or (no subcommand) the planner service."""

from __future__ import annotations

import sys


def _dispatch(argv: list[str]) -> int:
    if argv and argv[0] == "plan":
        from services.planner import cli

        return cli.main(argv[1:])
    from services.planner import service  # the Zenoh service adapter

    code = service.main(argv)
    return int(code) if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(_dispatch(sys.argv[1:]))
