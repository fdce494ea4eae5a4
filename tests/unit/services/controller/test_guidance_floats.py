"""The path follower's per-tick search in plain floats gives what its vectorised search gives (the
first search and long windows still use it): random 2D and 3D paths, a vehicle following each."""

from __future__ import annotations

import numpy as np
import pytest

from services.controller import guidance
from services.controller.guidance import GuidanceError, PathFollower


def fly(wp: np.ndarray, seed: int, **kw: float) -> list[tuple[float, ...]]:
    rng = np.random.default_rng(seed)
    f = PathFollower(wp, 1.0, **kw)
    p = wp[0] + rng.normal(0.0, 0.5, wp.shape[1])
    out = []
    for _ in range(150):
        g = f.command(p)
        out.append((*g.v_desired, g.cross_track, g.distance_to_go, g.progress, g.segment_index, g.arrived))
        p = p + 0.05 * np.asarray(g.v_desired) + rng.normal(0.0, 0.02, wp.shape[1])
    return out


@pytest.mark.parametrize("seed", range(12))
def test_float_window_equals_the_vectorised_one(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(seed)
    dim = 2 + seed % 2
    wp = np.cumsum(rng.normal(0.0, 2.0, size=(int(rng.integers(2, 30)), dim)), axis=0)
    kw = {"lookahead": float(rng.uniform(0.3, 2.0)), "cross_gain": float(seed % 3)}
    floats = fly(wp, seed, **kw)
    monkeypatch.setattr(guidance, "_FEW_SEGMENTS", 0)  # every window vectorised
    vectorised = fly(wp, seed, **kw)
    assert np.allclose(np.array(floats, dtype=float), np.array(vectorised, dtype=float), rtol=0.0, atol=1e-12)


def test_bad_positions_are_refused() -> None:
    f = PathFollower([[0.0, 0.0], [5.0, 0.0]], 1.0)
    for bad in ([1.0], [1.0, float("nan")], ["a", 0.0], [1.0, 2.0, 3.0], None):
        with pytest.raises(GuidanceError, match="finite coordinates"):
            f.command(bad)  # type: ignore[arg-type]
    assert f.progress == 0.0
