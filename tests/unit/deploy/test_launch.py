"""The launcher's command line (deploy/launch.py): numbers it cannot use are refused with one line before
anything starts."""

from __future__ import annotations

import pytest

from deploy.launch import parser


@pytest.mark.parametrize(("option", "value"), [
    ("--timeout", "-1"), ("--timeout", "nan"), ("--current-sigma", "0"), ("--current-sigma", "inf"),
    ("--speedup", "0"), ("--speedup", "1e9"), ("--speedup", "fast"),
    ("--realtime", "0"), ("--realtime", "100"), ("--realtime", "1.5"),
])
def test_a_number_it_cannot_use_is_refused_with_one_line(option: str, value: str,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        parser().parse_args([option, value])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("python -m deploy.launch: error: argument " + option), err


def test_the_defaults_are_accepted() -> None:
    ns = parser().parse_args([])
    assert (ns.timeout, ns.current_sigma, ns.speedup) == (0.0, 0.05, 1.0)
