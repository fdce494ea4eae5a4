"""The online drag fit (services/estimator/drag_fit.py): a vehicle with 30 % more drag than its model is
recovered from water-track samples, an unexcited one never is, bad input is refused and changes nothing."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from services.estimator import sources as src
from services.estimator import thrust_model as tm
from services.estimator.drag_fit import IN_USE, LEARNING, OFF, DragFit, DragFitConfig, DragFitError

MODEL_K = (48.827628, 61.460935, 68.97844)
TRUE_K = np.array(MODEL_K) * 1.3


def samples(n: int, rng: np.random.Generator, k=TRUE_K, bias=(0.0, 0.0, 0.0), noise=0.5,
            speed=(0.2, 0.6), both_signs=False):
    """(t, force, u, accel) of a vehicle with drag ``k`` flying at random water speeds, force noise [N]."""
    for i in range(n):
        u = rng.uniform(*speed, size=3) * (rng.choice([-1.0, 1.0], size=3) if both_signs else 1.0)
        u[2] = 0.0  # constant depth
        f = k * u * np.abs(u) + np.asarray(bias) + rng.normal(0.0, noise, 3)
        yield 0.5 * i, f, u, rng.normal(0.0, 0.02, 3)


def test_thirty_percent_more_drag_is_recovered_within_a_few_percent():
    fit = DragFit(DragFitConfig(model_k=MODEL_K))
    rng = np.random.default_rng(1)
    for t, f, u, a in samples(200, rng):
        fit.add(t, f, u, a)
    ax = fit.axes()
    for j in (0, 1):
        assert ax[j].state == IN_USE
        assert ax[j].k == pytest.approx(TRUE_K[j], rel=0.02), ax[j]
        assert ax[j].rel_se is not None and ax[j].rel_se < 0.03
        assert ax[j].samples == 200
    assert ax[2].state == LEARNING and ax[2].samples == 0  # never moved vertically
    assert fit.k()[2] == MODEL_K[2]
    assert list(fit.in_use()) == [True, True, False]
    assert np.isnan(fit.rel_se()[2])


def test_one_speed_never_in_use_a_constant_force_keeps_it_out_and_linear_drag_does_not():
    """At one operating point (holding station in a steady current) drag and a constant force (a
    tether's pull) cannot be told apart: not in use however many samples. With a spread of speeds a
    constant force shows in the joint fit and keeps the axis out of use; a linear drag term does not."""
    rng = np.random.default_rng(9)
    cfg = DragFitConfig(model_k=MODEL_K)
    hold = DragFit(cfg)
    for t, f, u, a in samples(240, rng, speed=(0.33, 0.38)):
        hold.add(t, f, u, a)
    assert [x.state for x in hold.axes()[:2]] == [LEARNING, LEARNING]
    assert hold.axes()[0].rel_se < 0.03 and hold.axes()[0].spread < 0.15
    tether = DragFit(cfg)
    for t, f, u, a in samples(240, rng, bias=(-3.5, -3.5, 0.0), speed=(0.3, 1.2)):
        tether.add(t, f, u, a)
    ax = tether.axes()
    assert [x.state for x in ax[:2]] == [LEARNING, LEARNING]
    assert ax[0].offset == pytest.approx(-3.5, abs=0.3)
    assert tether.status()["offset"][0] == pytest.approx(-3.5, abs=0.3)
    linear = DragFit(cfg)
    for t, f, u, a in samples(240, rng, speed=(0.3, 1.2)):
        linear.add(t, f + 2.0 * u, u, a)  # + 2 N/(m/s) linear drag, as drag_plus30.toml
    ax = linear.axes()
    assert [x.state for x in ax[:2]] == [IN_USE, IN_USE], ax
    assert abs(ax[0].offset) < 1.0


def test_in_use_only_with_enough_samples():
    fit = DragFit(DragFitConfig(model_k=MODEL_K, min_samples=30))
    rng = np.random.default_rng(2)
    states = []
    for t, f, u, a in samples(40, rng):
        fit.add(t, f, u, a)
        states.append(fit.axes()[0].state)
    assert states[:28] == [LEARNING] * 28 and states[-1] == IN_USE


def test_no_excitation_never_in_use():
    cfg = DragFitConfig(model_k=MODEL_K)
    fit = DragFit(cfg)
    rng = np.random.default_rng(3)
    for t, f, u, a in samples(300, rng, speed=(0.0, 0.1)):  # below min_speed
        assert fit.add(t, f, u, a) == (False, False, False)
    for t, f, u, a in samples(300, rng):  # fast, but accelerating hard
        assert fit.add(1000 + t, f, u, a + 1.0) == (False, False, False)
    for t, f, u, a in samples(300, rng):  # fast, but every axis's thrusters inside their deadzone
        assert fit.add(2000 + t, f, u, a, (True, True, True)) == (False, False, False)
    assert all(x.state == LEARNING and x.samples == 0 for x in fit.axes())
    assert list(fit.k()) == list(MODEL_K)
    assert fit.status(enabled=False)["state"] == [OFF, OFF, OFF]


def test_samples_closer_than_min_interval_count_once():
    fit = DragFit(DragFitConfig(model_k=MODEL_K, min_interval=0.4))
    u = np.array([0.4, 0.3, 0.0])
    f = TRUE_K * u * np.abs(u)
    assert fit.add(0.0, f, u, (0, 0, 0)) == (True, True, False)
    assert fit.add(0.1, f, u, (0, 0, 0)) == (False, False, False)
    assert fit.add(0.5, f, u, (0, 0, 0)) == (True, True, False)
    assert fit.axes()[0].samples == 2


@pytest.mark.parametrize("t, force, u, accel, dz", [
    (math.nan, (1, 1, 0), (0.3, 0.3, 0), (0, 0, 0), (False,) * 3),
    (1.0, (math.inf, 1, 0), (0.3, 0.3, 0), (0, 0, 0), (False,) * 3),
    (1.0, (1, 1), (0.3, 0.3, 0), (0, 0, 0), (False,) * 3),
    (1.0, (1, 1, 0), (0.3, math.nan, 0), (0, 0, 0), (False,) * 3),
    (1.0, (1, 1, 0), (0.3, 0.3, 0), ("a", 0, 0), (False,) * 3),
    (1.0, (1, 1, 0), (0.3, 0.3, 0), (0, 0, 0), (False, False)),
    (True, (1, 1, 0), (0.3, 0.3, 0), (0, 0, 0), (False,) * 3),
    # outliers: a drag 10x the model's, a force against the motion
    (1.0, (10 * 48.8 * 0.09, 1, 0), (0.3, 0.3, 0), (0, 0, 0), (False,) * 3),
    (1.0, (-4.0, 1, 0), (0.3, 0.3, 0), (0, 0, 0), (False,) * 3),
])
def test_bad_input_is_refused_and_changes_nothing(t, force, u, accel, dz):
    fit = DragFit(DragFitConfig(model_k=MODEL_K))
    rng = np.random.default_rng(4)
    for ti, f, ui, a in samples(60, rng):
        fit.add(ti, f, ui, a)
    before = copy.deepcopy(fit.__dict__), fit.axes(), fit.status()
    with pytest.raises(DragFitError):
        fit.add(t, force, u, accel, dz)
    assert fit.axes() == before[1] and fit.status() == before[2]
    assert fit.accepted == before[0]["accepted"] and fit._last_t == before[0]["_last_t"]


def test_an_outlier_against_the_window_is_refused():
    fit = DragFit(DragFitConfig(model_k=MODEL_K))
    rng = np.random.default_rng(5)
    for t, f, u, a in samples(60, rng, noise=0.2):
        fit.add(t, f, u, a)
    u = np.array([0.4, 0.4, 0.0])
    f = TRUE_K * u * np.abs(u)
    f[1] += 4.0  # within the bounds (k 1.7x), far off the fit
    axes = fit.axes()
    with pytest.raises(DragFitError, match="right.*outlier"):
        fit.add(100.0, f, u, (0, 0, 0))
    assert fit.axes() == axes  # the forward axis did not take it either


def test_k_is_bounded_and_a_fit_at_the_bound_is_not_used():
    cfg = DragFitConfig(model_k=MODEL_K, bounds=(0.5, 2.0))
    fit = DragFit(cfg)
    for i in range(100):  # every sample's k exactly at 1.99x: inside the bounds
        u = np.array([0.3 + 0.002 * i, 0.3, 0.0])
        fit.add(0.5 * i, 1.99 * np.array(MODEL_K) * u * u, u, (0, 0, 0))
    assert fit.axes()[0].state == IN_USE and fit.axes()[0].k <= 2.0 * MODEL_K[0]
    with pytest.raises(DragFitError, match="outside"):
        fit.add(1000.0, 2.5 * np.array(MODEL_K) * 0.09, (0.3, 0.3, 0.0), (0, 0, 0))


def test_a_constant_force_is_fitted_only_where_asked_and_identifiable():
    rng = np.random.default_rng(6)
    cfg = DragFitConfig(model_k=MODEL_K, fit_bias=(True, True, False))
    fit = DragFit(cfg)
    for t, f, u, a in samples(200, rng, bias=(3.0, -2.0, 0.0), both_signs=True):
        fit.add(t, f, u, a)
    ax = fit.axes()
    assert ax[0].state == IN_USE and ax[0].k == pytest.approx(TRUE_K[0], rel=0.03)
    assert ax[0].bias == pytest.approx(3.0, abs=0.2) and ax[1].bias == pytest.approx(-2.0, abs=0.2)
    # one direction and one speed only: k and the constant force cannot be told apart -> not in use
    fit = DragFit(cfg)
    for t, f, u, a in samples(200, rng, bias=(3.0, 0.0, 0.0), speed=(0.35, 0.36), noise=0.5):
        fit.add(t, f, u, a)
    assert fit.axes()[0].state == LEARNING


@pytest.mark.parametrize("kw", [dict(model_k=(1.0, 2.0)), dict(model_k=(0.0, 1.0, 1.0)),
                                dict(window=2), dict(min_samples=500), dict(bounds=(1.2, 3.0)),
                                dict(max_rel_se=math.nan), dict(fit_bias=(1, 0, 0))])
def test_bad_config_is_refused(kw):
    with pytest.raises(DragFitError):
        DragFitConfig(**{"model_k": MODEL_K, **kw})


def test_the_selector_learns_from_the_water_track_and_uses_the_fit_for_the_thrust_model():
    """The thrust model's source on a vehicle whose drag is 1.3x the model's: before the fit its water
    velocity is off by ~12 %, after a water-track phase it is right (within 1.5 %)."""
    model = tm.load(str(tm.DEFAULT_MODEL))
    sel = src.SourceSelector(src.SourceConfig(model=model), DragFit(DragFitConfig(model_k=model.drag)))
    plain = src.SourceSelector(src.SourceConfig(model=model))
    true_k = np.array(model.drag) * 1.3
    # PWMs pushing forward and right; the vehicle at its steady water velocity for the true drag
    pwm = [1650, 1580, 1350, 1420, 1500, 1500]
    f = tm.body_force(pwm, model) - np.asarray(model.bias)
    u_true = np.sign(f) * np.sqrt(np.abs(f) / true_k)
    rng = np.random.default_rng(7)
    for i in range(80):
        p = [x + int(rng.integers(-30, 30)) if j < 4 else x for j, x in enumerate(pwm)]
        fi = tm.body_force(p, model) - np.asarray(model.bias)
        ui = np.sign(fi) * np.sqrt(np.abs(fi) / true_k)
        m = sel.select(0.5 * i, (0.0, 0.0), motor_pwm=p, dvl_water_velocity=tuple(ui[:2]))
        assert m.source == "dvl"
    assert list(sel.fit.in_use()) == [True, True, False]
    got = sel.select(100.0, (0.0, 0.0), motor_pwm=pwm).velocity
    nominal = plain.select(100.0, (0.0, 0.0), motor_pwm=pwm).velocity
    assert np.linalg.norm(nominal - u_true[:2]) > 0.1 * np.linalg.norm(u_true[:2])
    assert np.linalg.norm(got - u_true[:2]) < 0.015 * np.linalg.norm(u_true[:2])
    # a refused sample is counted and changes nothing
    axes = sel.fit.axes()
    sel.select(101.0, (0.0, 0.0), motor_pwm=pwm, dvl_water_velocity=(-0.5, 0.4))
    assert sel.fit_refused == 1 and "forward" in (sel.fit_error or "") and sel.fit.axes() == axes


def test_the_fit_s_own_error_replaces_force_rel_sigma_on_its_axes():
    model = tm.load(str(tm.DEFAULT_MODEL))
    cfg = src.SourceConfig(model=model, force_rel_sigma=0.2, force_sigma=0.0)
    fit = DragFit(DragFitConfig(model_k=model.drag))
    sel, plain = src.SourceSelector(cfg, fit), src.SourceSelector(cfg)
    rng = np.random.default_rng(8)
    for t, f, u, a in samples(100, rng, k=np.array(model.drag) * 1.3, noise=0.3):
        fit.add(t, f, u, a)
    rel = fit.rel_se()
    assert 0.0 < rel[0] < 0.03 and 0.0 < rel[1] < 0.03
    pwm = [1650, 1580, 1350, 1420, 1500, 1500]
    m_fit = sel.select(0.0, (0.0, 0.0), motor_pwm=pwm)
    s_fit = np.diag(m_fit.systematic)
    s_plain = np.diag(plain.select(0.0, (0.0, 0.0), motor_pwm=pwm).systematic)
    # du = dF / (2 k |u|), dF = rel |F| (force_sigma 0): the fit's own error, at least its floor (10 %),
    # instead of force_rel_sigma's 20 %
    rel_sys = fit.sigma_rel()
    assert list(rel_sys[:2]) == [0.1, 0.1] and np.isnan(rel_sys[2])
    u = abs(m_fit.velocity[0])  # heading north: the body's forward axis
    assert s_plain[0] > 0.0 and s_fit[0] == pytest.approx((0.1 * u / 2) ** 2, rel=1e-6)
    assert s_fit[0] < 0.3 * s_plain[0]
