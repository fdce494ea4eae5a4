"""Argument types for the command lines: finite numbers in a range, MAVLink ids.

Each returns the value or raises ``argparse.ArgumentTypeError`` with the one-line reason
argparse prints after the option's name. Standard library only.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from exc


def number(lo: float, hi: float, unit: str, *, open_lo: bool = False) -> Callable[[str], float]:
    """A finite number in ``[lo, hi]`` (``(lo, hi]`` with ``open_lo``), ``unit`` named in the error."""
    def parse(text: str) -> float:
        x = _float(text)
        if not math.isfinite(x) or x < lo or x > hi or (open_lo and x == lo):
            raise argparse.ArgumentTypeError(
                f"must lie in {'(' if open_lo else '['}{lo:g}, {hi:g}] {unit}, got {text!r}")
        return x
    return parse


def rate(lo: float = 1.0, hi: float = 1000.0) -> Callable[[str], float]:
    """A loop or publication rate [Hz] in ``[lo, hi]``."""
    return number(lo, hi, "Hz")


def positive(text: str) -> float:
    """A finite number > 0."""
    x = _float(text)
    if not math.isfinite(x) or x <= 0.0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return x


def non_negative(text: str) -> float:
    """A finite number >= 0."""
    x = _float(text)
    if not math.isfinite(x) or x < 0.0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return x


def integer(lo: int, hi: int, unit: str = "") -> Callable[[str], int]:
    """An integer in ``lo..hi``, ``unit`` named in the error."""
    def parse(text: str) -> int:
        try:
            x = int(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from exc
        if not lo <= x <= hi:
            raise argparse.ArgumentTypeError(f"must lie in {lo}..{hi}{' ' + unit if unit else ''}, got {x}")
        return x
    return parse


def mavlink_id(text: str) -> int:
    """A MAVLink system or component id, 1..255."""
    return integer(1, 255)(text)
