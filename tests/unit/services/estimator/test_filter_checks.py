"""CurrentFilter's covariance checks and bound without numpy's eigen-solvers on the common path
(docs/performance.md, "Onboard CPU"): the same verdicts and results as the eigen-decomposition."""

from __future__ import annotations

import numpy as np
import pytest

from services.estimator.filter import CurrentFilter, FilterInputError, _definite


@pytest.mark.parametrize("n", [2, 3])
def test_definite_agrees_with_the_eigenvalues(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(500):
        a = rng.normal(size=(n, n))
        m = a @ a.T * rng.uniform(0.0, 2.0) - rng.uniform(0.0, 1.0) * np.eye(n)
        shift = rng.uniform(-0.5, 0.5)
        lo = float(np.linalg.eigvalsh(m).min()) + shift
        if abs(lo) > 1e-9:  # away from the boundary, where rounding decides
            assert _definite(m.tolist(), shift) == (lo > 0.0)


@pytest.mark.parametrize("cov, ok", [
    (((1e-4, 0.0), (0.0, 1e-4)), True),
    (((1.0, 1.0), (1.0, 1.0)), True),  # singular, positive semi-definite
    (((0.0, 0.0), (0.0, 0.0)), True),
    (((1e-4, 2e-4), (2e-4, 1e-4)), False),  # indefinite
    (((1e-4, 1e-5), (0.0, 1e-4)), False),  # not symmetric
    (((-1e-4, 0.0), (0.0, 1e-4)), False),
])
def test_water_cov_verdicts(cov, ok) -> None:
    f = CurrentFilter(2)
    if ok:
        f.update(1.0, (0.5, 0.0), water_velocity=(0.1, 0.0), water_cov=cov)
        assert f.samples == 1
    else:
        with pytest.raises(FilterInputError, match="symmetric positive semi-definite"):
            f.update(1.0, (0.5, 0.0), water_velocity=(0.1, 0.0), water_cov=cov)
        assert f.samples == 0


def test_bound_equals_the_clipped_eigen_decomposition() -> None:
    f = CurrentFilter(3, sigma0=1.0, p_min=1e-8)
    rng = np.random.default_rng(7)
    for scale in (1e-9, 1e-4, 0.5, 3.0):  # below p_min, inside, near and above sigma0^2
        a = rng.normal(size=(3, 3))
        p = a @ a.T * scale
        w, v = np.linalg.eigh(0.5 * (p + p.T))
        want = (v * np.clip(w, f.p_min, f.p_max)) @ v.T
        np.testing.assert_allclose(f._bound(p), want, rtol=1e-12, atol=1e-18)
