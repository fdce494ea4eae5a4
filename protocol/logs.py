"""Logging of every process: standard :mod:`logging` to stderr, one line per event.

Text by default (``TIME SERVICE LEVEL LOGGER: MESSAGE``); with ``json=True`` (``--log-json`` or
``[logging] json = true``) one JSON object per line for log shippers::

    {"time": "2026-01-02T03:04:05.678Z", "level": "INFO", "service": "planner", "vehicle": "uuv1",
     "logger": "services.planner.service", "message": "planner up: ..."}

A traceback stays on its event's line (``exc`` in JSON; `` | ``-joined in text).
"""

from __future__ import annotations

import json as _json
import logging
import sys
import time
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class LogOptions:
    """How a process logs: ``level`` (DEBUG...CRITICAL), ``json`` lines or text."""

    level: str = "INFO"
    json: bool = False


def _one_line(text: str) -> str:
    return " | ".join(ln for ln in text.splitlines() if ln.strip())


class TextFormatter(logging.Formatter):
    """``TIME SERVICE LEVEL LOGGER: MESSAGE`` on one line."""

    def __init__(self, service: str) -> None:
        super().__init__(f"%(asctime)s {service} %(levelname)s %(name)s: %(message)s")

    def format(self, record: logging.LogRecord) -> str:
        return _one_line(super().format(record))


class JsonFormatter(logging.Formatter):
    """One JSON object per record: time (ISO-8601 UTC), level, service, vehicle, logger, message."""

    def __init__(self, service: str, vehicle: str | None) -> None:
        super().__init__()
        self.service = service
        self.vehicle = vehicle

    def format(self, record: logging.LogRecord) -> str:
        t = time.gmtime(record.created)
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S", t) + f".{int(record.msecs):03d}Z"
        out = {"time": stamp, "level": record.levelname, "service": self.service, "vehicle": self.vehicle,
               "logger": record.name, "message": record.getMessage()}
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        elif record.exc_text:
            out["exc"] = record.exc_text
        return _json.dumps(out, ensure_ascii=False, default=str)


class StderrHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """A handler writing to whatever ``sys.stderr`` is when a record is emitted."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property  # type: ignore[override]
    def stream(self):  # type: ignore[no-untyped-def]
        return sys.stderr

    @stream.setter
    def stream(self, value: object) -> None:
        pass


_HANDLER_MARK = "_uuv_handler"


def configure_logging(service: str, level: str = "INFO", *, json: bool = False,
                      vehicle: str | None = None) -> None:
    """Log to stderr, including zenoh callback errors (logger ``zenoh.handlers``) and Python
    warnings. Calling it again replaces the handler it installed (and only that one)."""
    root = logging.getLogger()
    for h in list(root.handlers):
        if getattr(h, _HANDLER_MARK, False):
            root.removeHandler(h)
    handler = StderrHandler()
    setattr(handler, _HANDLER_MARK, True)
    handler.setFormatter(JsonFormatter(service, vehicle) if json else TextFormatter(service))
    root.addHandler(handler)
    root.setLevel(getattr(logging, level.upper(), logging.INFO))
    logging.getLogger("zenoh.handlers").setLevel(logging.WARNING)
    logging.captureWarnings(True)
