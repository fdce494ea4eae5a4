"""The planner service and its kernels' two forms (docs/planner.md, "Cold start and memory"): the demo is
planned with the plain kernels and no LLVM in the process; above ``compile_above`` the compiled kernels
are loaded at boot; the key and the option."""

from __future__ import annotations

import pytest

from bench.bench_coldstart import Bench
from bench.support.harness import ROOT
from services.planner.kernels import DEFAULT_COMPILE_ABOVE
from services.planner.service import parse_args

DEMO = ["--scenario", "scenarios/demo.toml"]


def test_compile_above_from_the_file_and_the_command_line(tmp_path, capsys):
    assert parse_args(DEMO).settings.compile_above == DEFAULT_COMPILE_ABOVE
    conf = tmp_path / "v.toml"
    conf.write_text("[planner]\ncompile_above = 500\n")
    assert parse_args(["--config", str(conf), *DEMO]).settings.compile_above == 500
    assert parse_args(["--config", str(conf), *DEMO, "--compile-above", "0"]).settings.compile_above == 0
    conf.write_text("[planner]\ncompile_above = -1\n")
    with pytest.raises(SystemExit):
        parse_args(["--config", str(conf), *DEMO])
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "[planner] compile_above" in err[0], err


@pytest.mark.process
def test_the_demo_plans_without_numba_and_compile_above_zero_loads_it(tmp_path):
    b = Bench(tmp_path)
    try:
        r = b.run(ROOT, "kern1", DEMO, (3.0, 3.0), (26.0, 26.0), wait_compiled=False)
        assert r["kernels"] == "plain" and not r["llvm"], r
        r = b.run(ROOT, "kern2", [*DEMO, "--compile-above", "0"], (3.0, 3.0), (26.0, 26.0),
                  wait_compiled=True)
        assert r["kernels"] == "compiled" and r["llvm"], r
    finally:
        b.close()
