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


def test_a_router_port_in_use_is_refused_with_one_line_and_nothing_starts(
        tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    """Another router on --port (a second launch): the launcher would connect to it and send its hold goal
    to the other stack's vehicle; it refuses before it starts anything."""
    import socket
    from pathlib import Path

    from deploy.launch import main

    demo = Path(__file__).resolve().parents[3] / "scenarios" / "demo.toml"
    with socket.create_server(("127.0.0.1", 0)) as busy:
        port = busy.getsockname()[1]
        rc = main(["--scenario", str(demo), "--port", str(port), "--log-dir", str(tmp_path)])
    out = capsys.readouterr()
    assert rc == 2
    err = out.err.strip().splitlines()
    assert len(err) == 1 and f"tcp/127.0.0.1:{port} is in use" in err[0], err
    assert "started" not in out.out and not list(tmp_path.iterdir())  # no child, no log
