"""The field's kernels plain and compiled give the same fields and paths (services/planner/kernels.py):
random 2D and 3D maps, resumed starts, incremental updates (invalidate / decrease), climbs, directed costs,
and a field that changes form mid-life; small maps never import numba (docs/planner.md, "Cold start and
memory")."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from bench.support.harness import ROOT
from services.planner import PlanningError, plan
from services.planner.field import NeuralField

PLAIN = 10**12  # compile_above: this field runs the plain kernels
COMPILED = 0  # ... the compiled ones


def free_cells(occ: np.ndarray, rng: np.random.Generator, k: int) -> list[tuple[int, ...]]:
    free = np.argwhere(~occ)
    pick = rng.choice(len(free), size=min(k, len(free)), replace=False)
    return [tuple(int(v) for v in free[i]) for i in pick]


def random_case(seed: int) -> tuple[np.ndarray, np.random.Generator]:
    rng = np.random.default_rng(seed)
    shape = (tuple(int(v) for v in rng.integers(8, 40, size=2)) if seed % 2 == 0
             else tuple(int(v) for v in rng.integers(4, 11, size=3)))
    return rng.random(shape) < rng.uniform(0.1, 0.35), rng


def same(a: NeuralField, b: NeuralField, starts: list[tuple[int, ...]]) -> None:
    """Both fields answer every start with the same path, length and D (to 1e-9), and agree on the
    completed distance array."""
    for s in starts:
        ra, rb = a.path_from(s), b.path_from(s)
        assert ra.reached == rb.reached
        if ra.reached:
            assert ra.length == pytest.approx(rb.length, abs=1e-9)
            assert a.distance(s) == pytest.approx(b.distance(s), abs=1e-9)
            assert np.array_equal(ra.path, rb.path), s
    da, db = a.distances, b.distances
    assert np.array_equal(np.isfinite(da), np.isfinite(db))
    assert np.allclose(da[np.isfinite(da)], db[np.isfinite(db)], rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(12))
def test_plain_and_compiled_fields_are_the_same(seed: int) -> None:
    occ, rng = random_case(seed)
    goal, *starts = free_cells(occ, rng, 9)
    a = NeuralField(occ, goal, compile_above=PLAIN)
    b = NeuralField(occ, goal, compile_above=COMPILED)
    assert not a.compiled and b.compiled
    same(a, b, starts)


@pytest.mark.parametrize("seed", range(8))
def test_incremental_updates_are_the_same(seed: int) -> None:
    """invalidate + rebuild_frontier (cells blocked) and decrease (cells freed on a complete field), each
    followed by climbs from random starts, on both forms."""
    occ, rng = random_case(100 + seed)
    goal, *starts = free_cells(occ, rng, 6)
    a = NeuralField(occ, goal, compile_above=PLAIN)
    b = NeuralField(occ, goal, compile_above=COMPILED)
    for step in range(6):
        a.path_from(starts[step % len(starts)])
        b.path_from(starts[step % len(starts)])
        cur = a.occupancy
        cells = [tuple(int(v) for v in c) for c in np.argwhere(np.ones_like(cur))]
        pick = [cells[i] for i in rng.choice(len(cells), size=max(1, len(cells) // 25), replace=False)]
        pick = [c for c in pick if c != goal and c not in starts]
        blocked = step % 2 == 0
        if not blocked:
            a.complete()
            b.complete()
        a.update(pick, blocked)
        b.update(pick, blocked)
        same(a, b, starts)


@pytest.mark.parametrize("cost", ["time", "energy"])
@pytest.mark.parametrize("seed", range(4))
def test_directed_costs_are_the_same(cost: str, seed: int) -> None:
    occ, rng = random_case(200 + seed)
    goal, *starts = free_cells(occ, rng, 6)
    currents: list[object] = [tuple(rng.uniform(-0.6, 0.6, size=occ.ndim)),
                              rng.uniform(-0.8, 0.8, size=occ.shape + (occ.ndim,))]
    for current in currents:
        for nb in ([None, 16] if occ.ndim == 2 else [None]):
            kw = dict(cost=cost, speed=1.0, current=current, cell_size=1.5, neighbours=nb)
            a = NeuralField(occ, goal, compile_above=PLAIN, **kw)  # type: ignore[arg-type]
            b = NeuralField(occ, goal, compile_above=COMPILED, **kw)  # type: ignore[arg-type]
            same(a, b, starts)


def test_a_field_that_changes_form_mid_life() -> None:
    """Solved partly plain, then resumed compiled (as after the service's warm-up): the same as plain
    throughout."""
    occ, rng = random_case(300)
    goal, *starts = free_cells(occ, rng, 8)
    ref = NeuralField(occ, goal, compile_above=PLAIN)
    mixed = NeuralField(occ, goal, compile_above=PLAIN)
    mixed.path_from(starts[0])
    mixed.update(starts[-2:], True)
    ref.update(starts[-2:], True)
    mixed._compile_above = COMPILED  # the form is chosen per kernel call
    assert mixed.compiled
    same(ref, mixed, starts[:-2])


def test_plan_takes_the_threshold_and_refuses_a_bad_one() -> None:
    occ = np.zeros((6, 6), dtype=bool)
    r1 = plan(occ, (0, 0), (5, 4), compile_above=PLAIN)
    r2 = plan(occ, (0, 0), (5, 4), compile_above=COMPILED)
    assert r1.length == pytest.approx(r2.length, abs=1e-12)
    for bad in (-1, 1.5, True, "many"):
        with pytest.raises(PlanningError, match="compile_above"):
            NeuralField(occ, (0, 0), compile_above=bad)  # type: ignore[arg-type]


def run_python(code: str) -> str:
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


@pytest.mark.process
def test_a_small_map_never_imports_numba() -> None:
    """A field at or below the threshold plans, updates and climbs with numba never imported; one above
    it imports numba."""
    out = run_python(
        "import sys, numpy as np\n"
        "from services.planner import plan\n"
        "from services.planner.field import NeuralField\n"
        "occ = np.zeros((30, 30), dtype=bool); occ[10:20, 5:25] = True\n"
        "f = NeuralField(occ, (29, 29), compile_above=900)\n"
        "r = f.path_from((0, 0)); f.update([(25, 25)], True); f.complete(); f.update([(25, 25)], False)\n"
        "t = NeuralField(occ, (29, 29), compile_above=900, cost='time', speed=1.0, current=(0.3, 0.1))\n"
        "t.path_from((0, 0))\n"
        "print('numba' in sys.modules, round(r.length, 6))\n"
        "plan(occ, (0, 0), (29, 29), compile_above=899)\n"
        "print('numba' in sys.modules)\n")
    assert out.splitlines() == ["False 50.384776", "True"]


@pytest.mark.process
def test_after_the_warm_up_every_field_runs_compiled() -> None:
    """The warm-up compiles every kernel; the helpers are inlined into them (never compiled on their own:
    their dispatchers have no signature); then even a small field runs compiled."""
    out = run_python(
        "from services.planner import kernels, _jit, _kernels\n"
        "from services.planner.field import NeuralField\n"
        "import numpy as np\n"
        "f = NeuralField(np.zeros((4, 4), bool), (0, 0))\n"
        "a = (f.compiled, kernels.status())\n"
        "kernels.warm_up()\n"
        "K = kernels.compiled()\n"
        "tags = {n: _jit.options(o) for n, o in vars(_kernels).items() if _jit.options(o) is not None}\n"
        "kern = [n for n, o in tags.items() if not o]\n"
        "inl = [n for n, o in tags.items() if o.get('inline') == 'always']\n"
        "print(*a, kernels.status(), f.compiled, NeuralField(np.zeros((4, 4), bool), (0, 0)).compiled)\n"
        "print(len(kern), all(getattr(K, n).signatures for n in kern), len(inl) > 10,\n"
        "      any(getattr(K, n).signatures for n in inl))\n")
    assert out.splitlines() == ["False plain compiled True True", "8 True True False"]


@pytest.mark.process
def test_a_cached_kernel_loads_without_numba_registries_or_scipy() -> None:
    """With numba's cache filled, a new process loads every kernel on its first call without numba's
    typing / lowering registries (numba.np.arraymath never imported) nor scipy.linalg, and plans as the
    plain form does (the length of test_a_small_map_never_imports_numba)."""
    code = (
        "import sys, numpy as np\n"
        "from services.planner import kernels, _jit\n"
        "from services.planner.field import NeuralField\n"
        "kernels.warm_up()\n"
        "K = kernels.compiled()\n"
        "occ = np.zeros((30, 30), dtype=bool); occ[10:20, 5:25] = True\n"
        "print(round(NeuralField(occ, (29, 29), compile_above=0).path_from((0, 0)).length, 6))\n"
        "print(all(_jit.dispatcher(K, n).stats.cache_hits for n in K.__kernels__),\n"
        "      'numba.np.arraymath' in sys.modules, 'scipy.linalg' in sys.modules)\n")
    run_python(code)  # fills the cache if this tree's kernels changed
    assert run_python(code).splitlines() == ["50.384776", "True False False"]


def run_command(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "services.planner", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=600, env=env)


def fresh_cache_env(tmp_path) -> dict[str, str]:
    import os

    return {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": str(ROOT)}


@pytest.mark.process
def test_the_compile_command_fills_the_cache_with_the_named_kernels(tmp_path) -> None:
    env = fresh_cache_env(tmp_path)
    r = run_command(["compile", "along_max"], env)
    assert r.returncode == 0, r.stderr
    assert [line.split()[:2] for line in r.stdout.splitlines()] == [["compiled", "along_max"]]
    r = subprocess.run([sys.executable, "-c", "from services.planner import kernels, _jit\n"
                        "K = kernels.compiled()\n"
                        "print(sorted(n for n in K.__kernels__ if _jit.cached(_jit.dispatcher(K, n))))"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert r.stdout.strip() == "['along_max']", r.stderr
    r = run_command(["compile", "along_max", "nope"], env)
    assert r.returncode == 2 and r.stdout == ""
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "unknown kernel nope" in err[0] and "search" in err[0], err


@pytest.mark.process
def test_the_service_warm_up_compiles_in_a_compile_process_and_a_goal_meanwhile_runs_without_it(
        tmp_path) -> None:
    """An empty cache: the planner's warm-up hands every kernel to a ``compile`` process without importing
    numba; a goal meanwhile is answered by the numpy search and the plain climb while that process still
    compiles (it does not wait for it), exactly; then the warm-up loads every kernel from the cache (a hit
    each, none compiled here)."""
    code = ("import numpy as np\n"
            "from services.planner import kernels, _jit\n"
            "from services.planner.field import NeuralField\n"
            "from services.planner.service import start_warm_up\n"
            "children = []\n"
            "t = start_warm_up(children)\n"
            "occ = np.zeros((250, 250), bool); occ[40:210, 120] = True\n"
            "r = NeuralField(occ, (249, 249), compile_above=0).path_from((0, 0))\n"
            "ref = NeuralField(occ, (249, 249), compile_above=10**12).path_from((0, 0))\n"
            "import sys\n"
            "print(abs(r.length - ref.length) < 1e-9, len(children), children[0].poll() is None,\n"
            "      'numba' in sys.modules)\n"
            "t.join()\n"
            "K = kernels.compiled()\n"
            "st = {n: _jit.dispatcher(K, n).stats for n in K.__kernels__}\n"
            "print(children[0].wait(), kernels.status(), sorted(kernels.elsewhere))\n"
            "print(any(s.cache_misses for s in st.values()), all(s.cache_hits for s in st.values()))\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=900,
                       env=fresh_cache_env(tmp_path))
    assert r.returncode == 0, r.stderr
    # numba is not imported while the process compiles a goal's kernels (the cache is known empty without it)
    assert r.stdout.strip().splitlines() == ["True 1 True False", "0 compiled []", "False True"], r.stderr


def test_a_compile_process_that_cannot_start_leaves_no_kernel_waiting() -> None:
    from services.planner import _jit, _kernels, service

    space = _jit.compile_module(_kernels)  # its own dispatchers: none called yet
    assert service.compile_elsewhere(space, ["invalidate"], [str(ROOT / "no-such-python")]) is None
    assert space.invalidate.elsewhere.is_set()  # its first call compiles (or loads) here at once


def test_the_bit_helpers_compiled_twins_give_the_plain_forms_values() -> None:
    """``_bitlen`` / ``_lowbit`` run numba intrinsics compiled (services/planner/_intrinsics.py) and shifts /
    a De Bruijn table plain: the same values over every bit position and random integers."""
    from services.planner import _jit, _kernels, kernels

    space = kernels.compiled()
    bitlen = _jit.dispatcher(space, "_bitlen")
    rng = np.random.default_rng(0)
    values = [0, 1, 2, 3, 2**62, 2**63 - 1] + [int(v) for v in rng.integers(0, 2**63 - 1, 200)]
    values += [1 << k for k in range(63)] + [(1 << k) - 1 for k in range(1, 63)]
    for v in values:
        assert _kernels._bitlen(v) == v.bit_length() == bitlen(np.int64(v))
    lowbit = _jit.dispatcher(space, "_lowbit")
    for k in range(32):
        assert _kernels._lowbit(1 << k) == k == lowbit(np.int64(1 << k))


def test_the_kernel_names_without_numba_are_the_compiled_forms() -> None:
    from services.planner import _jit, _kernels, kernels

    assert _jit.kernel_names(_kernels) == kernels.compiled().__kernels__


def test_an_empty_cache_is_told_without_numba(tmp_path, monkeypatch) -> None:
    """``nothing_cached``: only where numba would look (``$NUMBA_CACHE_DIR`` alone when set; else the
    module's ``__pycache__`` and the user-wide folder), only the module's own index files."""
    import types

    from services.planner import _jit

    src = tmp_path / "pkg" / "mod.py"
    src.parent.mkdir()
    src.write_text("")
    mod = types.ModuleType("mod")
    mod.__file__ = str(src)
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _jit.nothing_cached(mod)
    (src.parent / "__pycache__").mkdir()
    (src.parent / "__pycache__" / "other.f-3.py311.nbi").write_bytes(b"")
    assert _jit.nothing_cached(mod)  # another module's
    (src.parent / "__pycache__" / "mod.f-3.py311.nbi").write_bytes(b"")
    assert not _jit.nothing_cached(mod)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "chosen"))
    assert _jit.nothing_cached(mod)  # numba looks only there
    (tmp_path / "chosen" / "pkg_0123").mkdir(parents=True)
    (tmp_path / "chosen" / "pkg_0123" / "mod.f-3.py311.nbi").write_bytes(b"")
    assert not _jit.nothing_cached(mod)
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    (src.parent / "__pycache__" / "mod.f-3.py311.nbi").unlink()
    (tmp_path / "xdg" / "numba" / "x").mkdir(parents=True)
    (tmp_path / "xdg" / "numba" / "x" / "mod.g-9.py311.nbi").write_bytes(b"")
    assert not _jit.nothing_cached(mod)  # the user-wide folder
    assert not _jit.nothing_cached(types.ModuleType("nofile"))
