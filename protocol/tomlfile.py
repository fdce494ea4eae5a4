"""Reading a TOML file of the project (a scenario, a vehicle's hydrodynamics) with one-line errors.

What the files hold is their readers' (protocol.scenario, sim.hydro_file; docs/configuration.md);
this module only reads the text and the TOML.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict[str, Any]:
    """The table of the TOML file ``path``; ``error(message)`` in one line naming ``what`` (e.g.
    ``"scenario file"``) and the path when it does not exist, cannot be read or is not TOML."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise error(f"{what} {p} does not exist") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"cannot read {what} {p}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {p} is not valid TOML: {exc}") from exc
