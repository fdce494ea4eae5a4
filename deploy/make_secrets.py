"""Generate the secrets of one vehicle into a folder (docs/security.md).

    python -m deploy.make_secrets DIR [--operator NAME ...] [--viewer NAME ...] [--force]

Writes, each file mode 0600 in a folder of mode 0700:

* ``zenoh-dictionary.txt``: the router's ``transport/auth/usrpwd/dictionary_file``, one
  ``user:password`` line per account;
* ``<account>.credentials``: ``user:password`` for one process (``--credentials FILE`` or
  ``UUV_ZENOH_CREDENTIALS=FILE``), for the services planner, estimator, controller, sim and for
  every operator and viewer account;
* ``mavlink-signing.key``: a 32-byte MAVLink 2 signing key as 64 hexadecimal characters
  (``--signing-key FILE`` of the simulator/vehicle side and of the controller).

Passwords are 32 random URL-safe characters from :mod:`secrets`. Existing files are kept
unless ``--force``. The account names must match the subjects of deploy/zenohd-secure.json5.
"""

from __future__ import annotations

import argparse
import os
import re
import secrets
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from protocol.keys import SERVICES

DICTIONARY = "zenoh-dictionary.txt"
SIGNING_KEY = "mavlink-signing.key"
CREDENTIALS_SUFFIX = ".credentials"
_NAME = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


@dataclass(frozen=True, slots=True)
class Secrets:
    """What :func:`make_secrets` wrote: the folder, the accounts' passwords, the file paths."""

    folder: Path
    passwords: dict[str, str]

    @property
    def dictionary(self) -> Path:
        return self.folder / DICTIONARY

    @property
    def signing_key(self) -> Path:
        return self.folder / SIGNING_KEY

    def credentials(self, account: str) -> Path:
        return self.folder / f"{account}{CREDENTIALS_SUFFIX}"


def _write_private(path: Path, data: bytes, force: bool) -> None:
    """Write ``data`` to ``path`` created with mode 0600 (never readable by others, not even
    for a moment)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | (0 if force else os.O_EXCL)
    fd = os.open(path, flags, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, data)
    finally:
        os.close(fd)


def make_secrets(folder: Path, *, operators: Iterable[str] = ("operator",),
                 viewers: Iterable[str] = ("viewer",), force: bool = False) -> Secrets:
    """Generate passwords for the services and ``operators``/``viewers``, the dictionary, the
    credential files and a signing key in ``folder``. Raises FileExistsError for a file that
    exists (unless ``force``), ValueError for a bad account name."""
    accounts = [*SERVICES, *operators, *viewers]
    for name in accounts:
        if not _NAME.match(name):
            raise ValueError(f"account name {name!r}: use 1-64 letters, digits, '_' or '-'")
    if len(set(accounts)) != len(accounts):
        raise ValueError(f"account names must be distinct, got {accounts}")
    folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    os.chmod(folder, 0o700)
    passwords = {name: secrets.token_urlsafe(24) for name in accounts}
    out = Secrets(folder, passwords)
    if not force:
        targets = [out.dictionary, out.signing_key, *(out.credentials(a) for a in accounts)]
        existing = [str(p) for p in targets if p.exists()]
        if existing:
            raise FileExistsError(f"would overwrite {', '.join(existing)} (use --force)")
    lines = "".join(f"{user}:{pw}\n" for user, pw in passwords.items())
    _write_private(out.dictionary, lines.encode("ascii"), force)
    for user, pw in passwords.items():
        _write_private(out.credentials(user), f"{user}:{pw}\n".encode("ascii"), force)
    _write_private(out.signing_key, (secrets.token_bytes(32).hex() + "\n").encode("ascii"), force)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m deploy.make_secrets", description=__doc__.split("\n")[0])
    p.add_argument("folder", type=Path, help="where to write the secrets (created, mode 0700)")
    p.add_argument("--operator", action="append", default=None, metavar="NAME",
                   help="operator account (may send goals and map updates); default: operator")
    p.add_argument("--viewer", action="append", default=None, metavar="NAME",
                   help="read-only account; default: viewer")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    ns = p.parse_args(argv)
    try:
        out = make_secrets(ns.folder, operators=ns.operator or ["operator"],
                           viewers=ns.viewer or ["viewer"], force=ns.force)
    except (FileExistsError, ValueError, OSError) as exc:
        print(f"make_secrets: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out.dictionary}, {out.signing_key} and credentials for "
          f"{', '.join(out.passwords)} in {out.folder}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
