"""protocol.cli_args: the argument types every command line uses, and their one-line errors."""

from __future__ import annotations

import argparse
import math

import pytest

from protocol import cli_args


def test_number_closed_and_open_ranges():
    assert cli_args.number(1.0, 200.0, "Hz")("1") == 1.0
    assert cli_args.number(0.0, 20.0, "m/s", open_lo=True)("20") == 20.0
    with pytest.raises(argparse.ArgumentTypeError, match=r"^must lie in \(0, 20\] m/s, got '0'$"):
        cli_args.number(0.0, 20.0, "m/s", open_lo=True)("0")
    with pytest.raises(argparse.ArgumentTypeError, match=r"^must lie in \[1, 200\] Hz, got '201'$"):
        cli_args.number(1.0, 200.0, "Hz")("201")
    with pytest.raises(argparse.ArgumentTypeError, match=r"^must lie in \[1, 200\] Hz, got 'nan'$"):
        cli_args.number(1.0, 200.0, "Hz")("nan")
    with pytest.raises(argparse.ArgumentTypeError, match=r"^expected a number, got 'fast'$"):
        cli_args.number(1.0, 200.0, "Hz")("fast")


def test_rate_is_a_number_in_hz():
    assert cli_args.rate(1.0, 1000.0)("50") == 50.0
    with pytest.raises(argparse.ArgumentTypeError, match=r"^must lie in \[1, 1000\] Hz, got '0.5'$"):
        cli_args.rate(1.0, 1000.0)("0.5")


def test_positive_and_non_negative():
    assert cli_args.positive("0.1") == 0.1 and cli_args.non_negative("0") == 0.0
    with pytest.raises(argparse.ArgumentTypeError, match=r"^must be a finite number > 0, got '0'$"):
        cli_args.positive("0")
    with pytest.raises(argparse.ArgumentTypeError, match=r"^must be a finite number >= 0, got '-1'$"):
        cli_args.non_negative("-1")
    for bad in ("inf", "nan"):
        with pytest.raises(argparse.ArgumentTypeError):
            cli_args.positive(bad)
    assert not math.isnan(cli_args.non_negative("1e3"))


def test_mavlink_id():
    assert cli_args.mavlink_id("1") == 1 and cli_args.mavlink_id("255") == 255
    with pytest.raises(argparse.ArgumentTypeError, match=r"^must lie in 1\.\.255, got 0$"):
        cli_args.mavlink_id("0")
    with pytest.raises(argparse.ArgumentTypeError, match=r"^expected an integer, got '1.5'$"):
        cli_args.mavlink_id("1.5")


def test_an_option_error_names_the_option():
    p = argparse.ArgumentParser(prog="x", exit_on_error=False)
    p.add_argument("--rate", type=cli_args.rate(1.0, 1000.0))
    with pytest.raises(argparse.ArgumentError, match=r"must lie in \[1, 1000\] Hz, got '2000'"):
        p.parse_args(["--rate", "2000"])
