"""Tests for mbd.curves: agreement with OpenSim 4.6 and analytic properties."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mbd.curves import (
    ActiveForceLengthCurve,
    FiberForceLengthCurve,
    ForceVelocityCurve,
    TendonForceLengthCurve,
)

AFL_ARGS = (0.5, 0.75, 1.7, 0.5, 0.0)
FFL_ARGS = (0.1, 0.6, 0.3, 4.0, 0.5)
FV_ARGS = (0.1, 0.3, 4.0, 0.05, 0.2, 1.6, 0.3, 0.7)
TFL_ARGS = (0.04, 40.0, 0.5, 0.7)

# (id, our constructor args, OpenSim class name, OpenSim constructor args)
CASES = [
    ("afl-default", ActiveForceLengthCurve, (), "ActiveForceLengthCurve", ()),
    ("afl-custom", ActiveForceLengthCurve, AFL_ARGS, "ActiveForceLengthCurve",
     AFL_ARGS),
    ("ffl-default", FiberForceLengthCurve, (), "FiberForceLengthCurve", ()),
    ("ffl-custom", FiberForceLengthCurve, FFL_ARGS, "FiberForceLengthCurve",
     FFL_ARGS),
    ("fv-default", ForceVelocityCurve, (), "ForceVelocityCurve", ()),
    ("fv-custom", ForceVelocityCurve, FV_ARGS, "ForceVelocityCurve", FV_ARGS),
    ("tfl-default", TendonForceLengthCurve, (), "TendonForceLengthCurve", ()),
    ("tfl-custom", TendonForceLengthCurve, TFL_ARGS, "TendonForceLengthCurve",
     TFL_ARGS),
    ("tfl-derived", TendonForceLengthCurve, (0.1,), "TendonForceLengthCurve",
     (0.1,)),
]


def _sample_points(curve) -> np.ndarray:
    lo, hi = curve.domain
    width = hi - lo
    xs = np.linspace(lo - 0.25 * width, hi + 0.25 * width, 200)
    knots = curve._curve.px[:, 0]
    return np.concatenate([xs, knots, [hi]])


# ----------------------------------------------------------------------------
# Agreement with OpenSim (only when the opensim package is importable)
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("ours, args, osim_name, osim_args",
                         [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_matches_opensim(ours, args, osim_name, osim_args):
    osim = pytest.importorskip("opensim")
    mine = ours(*args)
    ref = getattr(osim, osim_name)(*osim_args)
    xs = _sample_points(mine)
    val = np.array([ref.calcValue(float(x)) for x in xs])
    der = np.array([ref.calcDerivative(float(x), 1) for x in xs])
    np.testing.assert_allclose(mine(xs), val, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(mine.derivative(xs), der, rtol=1e-6, atol=1e-9)
    dom = ref.getCurveDomain()
    np.testing.assert_allclose(mine.domain, (dom.get(0), dom.get(1)), rtol=1e-14)


def test_ffl_derived_from_strains_matches_opensim():
    osim = pytest.importorskip("opensim")
    ref = osim.FiberForceLengthCurve()
    ref.setCurveStrains(0.05, 0.5)
    mine = FiberForceLengthCurve(strain_at_zero_force=0.05,
                                 strain_at_one_norm_force=0.5)
    xs = _sample_points(mine)
    np.testing.assert_allclose(mine(xs), [ref.calcValue(float(x)) for x in xs],
                               rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(mine.derivative(xs),
                               [ref.calcDerivative(float(x), 1) for x in xs],
                               rtol=1e-6, atol=1e-9)
    assert mine.stiffness_at_one_norm_force_in_use == pytest.approx(
        ref.getStiffnessAtOneNormForceInUse(), rel=1e-15)


def test_defaults_match_opensim():
    osim = pytest.importorskip("opensim")
    a, ra = ActiveForceLengthCurve(), osim.ActiveForceLengthCurve()
    assert (a.min_norm_active_fiber_length, a.transition_norm_fiber_length,
            a.max_norm_active_fiber_length, a.shallow_ascending_slope,
            a.minimum_value) == (
        ra.getMinActiveFiberLength(), ra.getTransitionFiberLength(),
        ra.getMaxActiveFiberLength(), ra.getShallowAscendingSlope(),
        ra.getMinValue())
    f, rf = FiberForceLengthCurve(), osim.FiberForceLengthCurve()
    assert (f.strain_at_zero_force, f.strain_at_one_norm_force,
            f.stiffness_at_low_force_in_use, f.stiffness_at_one_norm_force_in_use,
            f.curviness_in_use) == (
        rf.getStrainAtZeroForce(), rf.getStrainAtOneNormForce(),
        rf.getStiffnessAtLowForceInUse(), rf.getStiffnessAtOneNormForceInUse(),
        rf.getCurvinessInUse())
    v, rv = ForceVelocityCurve(), osim.ForceVelocityCurve()
    assert (v.concentric_slope_at_vmax, v.concentric_slope_near_vmax,
            v.isometric_slope, v.eccentric_slope_at_vmax,
            v.eccentric_slope_near_vmax,
            v.max_eccentric_velocity_force_multiplier, v.concentric_curviness,
            v.eccentric_curviness) == (
        rv.getConcentricSlopeAtVmax(), rv.getConcentricSlopeNearVmax(),
        rv.getIsometricSlope(), rv.getEccentricSlopeAtVmax(),
        rv.getEccentricSlopeNearVmax(),
        rv.getMaxEccentricVelocityForceMultiplier(),
        rv.getConcentricCurviness(), rv.getEccentricCurviness())
    t, rt = TendonForceLengthCurve(), osim.TendonForceLengthCurve()
    assert (t.strain_at_one_norm_force, t.stiffness_at_one_norm_force_in_use,
            t.norm_force_at_toe_end_in_use, t.curviness_in_use) == (
        rt.getStrainAtOneNormForce(), rt.getStiffnessAtOneNormForceInUse(),
        rt.getNormForceAtToeEndInUse(), rt.getCurvinessInUse())


# ----------------------------------------------------------------------------
# Analytic properties (no OpenSim needed)
# ----------------------------------------------------------------------------


@pytest.mark.parametrize("args", [(), AFL_ARGS])
def test_active_force_length_properties(args):
    c = ActiveForceLengthCurve(*args)
    assert c(1.0) == pytest.approx(1.0, abs=1e-14)
    assert c.derivative(1.0) == pytest.approx(0.0, abs=1e-12)
    x0, x3, ymin = (c.min_norm_active_fiber_length,
                    c.max_norm_active_fiber_length, c.minimum_value)
    assert c(x0) == pytest.approx(ymin, abs=1e-14)
    assert c(x3) == pytest.approx(ymin, abs=1e-14)
    outside = np.array([x0 - 0.3, x0 - 1e-9, x3 + 1e-9, x3 + 2.0])
    np.testing.assert_allclose(c(outside), ymin, atol=1e-12)
    np.testing.assert_allclose(c.derivative(outside), 0.0, atol=1e-6)
    xs = np.linspace(0.0, 2.5, 2001)
    assert np.all(c(xs) <= 1.0 + 1e-12) and np.all(c(xs) >= ymin - 1e-12)


@pytest.mark.parametrize("args", [(), FFL_ARGS, (0.05, 0.5)])
def test_fiber_force_length_properties(args):
    c = FiberForceLengthCurve(*args)
    e0, e1 = c.strain_at_zero_force, c.strain_at_one_norm_force
    k = c.stiffness_at_one_norm_force_in_use
    assert c(1.0 + e0) == pytest.approx(0.0, abs=1e-14)
    assert c.derivative(1.0 + e0) == pytest.approx(0.0, abs=1e-12)
    assert c(1.0 + e1) == pytest.approx(1.0, abs=1e-14)
    assert c.derivative(1.0 + e1) == pytest.approx(k, rel=1e-12)
    assert c(1.0 + e1 + 0.2) == pytest.approx(1.0 + 0.2 * k, rel=1e-12)
    assert c(1.0 + e0 - 0.3) == 0.0
    ys = c(np.linspace(0.5, 2.5, 2001))
    assert np.all(np.diff(ys) >= -1e-14)


def test_fiber_force_length_derived_defaults():
    c = FiberForceLengthCurve(strain_at_zero_force=0.05,
                              strain_at_one_norm_force=0.5)
    assert c.stiffness_at_low_force_in_use == 0.2
    assert c.stiffness_at_one_norm_force_in_use == pytest.approx(2.0 / 0.45)
    assert c.curviness_in_use == 0.75


@pytest.mark.parametrize("args", [(), FV_ARGS])
def test_force_velocity_properties(args):
    c = ForceVelocityCurve(*args)
    assert c(0.0) == pytest.approx(1.0, abs=1e-14)
    assert c.derivative(0.0) == pytest.approx(c.isometric_slope, rel=1e-12)
    assert c(-1.0) == pytest.approx(0.0, abs=1e-14)
    assert c.derivative(-1.0) == pytest.approx(c.concentric_slope_at_vmax,
                                               abs=1e-12)
    fmax = c.max_eccentric_velocity_force_multiplier
    assert c(1.0) == pytest.approx(fmax, abs=1e-14)
    assert c.derivative(1.0) == pytest.approx(c.eccentric_slope_at_vmax,
                                              abs=1e-12)
    near_c = 0.05 * (c.concentric_slope_near_vmax + c.concentric_slope_at_vmax)
    assert c(-0.9) == pytest.approx(near_c, abs=1e-14)
    assert c.derivative(-0.9) == pytest.approx(c.concentric_slope_near_vmax,
                                               rel=1e-12)
    assert c(-1.5) == pytest.approx(-0.5 * c.concentric_slope_at_vmax, abs=1e-14)
    assert c(1.5) == pytest.approx(fmax + 0.5 * c.eccentric_slope_at_vmax,
                                   abs=1e-14)
    ys = c(np.linspace(-1.5, 1.5, 2001))
    assert np.all(np.diff(ys) >= -1e-14)


@pytest.mark.parametrize("args", [(), TFL_ARGS, (0.1,)])
def test_tendon_force_length_properties(args):
    c = TendonForceLengthCurve(*args)
    e, k = c.strain_at_one_norm_force, c.stiffness_at_one_norm_force_in_use
    f_toe = c.norm_force_at_toe_end_in_use
    assert c(1.0) == pytest.approx(0.0, abs=1e-14)
    assert c.derivative(1.0) == pytest.approx(0.0, abs=1e-12)
    assert c(1.0 + e) == pytest.approx(1.0, abs=1e-12)
    assert c.derivative(1.0 + e) == pytest.approx(k, rel=1e-12)
    x_toe = (f_toe - 1.0) / k + 1.0 + e
    assert c.domain[1] == pytest.approx(x_toe, rel=1e-15)
    assert c(x_toe) == pytest.approx(f_toe, abs=1e-13)
    assert c(0.9) == 0.0 and c.derivative(0.9) == 0.0
    ys = c(np.linspace(0.9, 1.0 + 2.0 * e, 2001))
    assert np.all(np.diff(ys) >= -1e-14)


def test_tendon_derived_defaults():
    c = TendonForceLengthCurve(0.1)
    assert c.stiffness_at_one_norm_force_in_use == pytest.approx(13.75)
    assert c.norm_force_at_toe_end_in_use == pytest.approx(2.0 / 3.0)
    assert c.curviness_in_use == 0.5


@pytest.mark.parametrize("ours, args", [c[1:3] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_derivative_matches_finite_differences(ours, args):
    c = ours(*args)
    xs = _sample_points(c)
    h = 1e-6
    fd = (c(xs + h) - c(xs - h)) / (2.0 * h)
    scale = max(1.0, float(np.max(np.abs(c.derivative(xs)))))
    np.testing.assert_allclose(c.derivative(xs), fd, rtol=1e-5,
                               atol=1e-5 * scale)


@pytest.mark.parametrize("ours, args", [c[1:3] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_vectorised_matches_scalar(ours, args):
    c = ours(*args)
    xs = _sample_points(c)[::7]
    grid = xs.reshape(1, -1).repeat(2, axis=0)
    assert c(grid).shape == grid.shape
    assert isinstance(c(float(xs[0])), float)
    assert isinstance(c.derivative(float(xs[0])), float)
    np.testing.assert_array_equal(c(xs), [c(float(x)) for x in xs])
    np.testing.assert_array_equal(c.value(xs), c(xs))
    np.testing.assert_array_equal(c.derivative(xs),
                                  [c.derivative(float(x)) for x in xs])
    assert np.isnan(c(np.nan)) and np.isnan(c.derivative(np.nan))


def test_curves_are_immutable_and_hashable():
    c = TendonForceLengthCurve()
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.strain_at_one_norm_force = 0.1  # type: ignore[misc]
    assert c == TendonForceLengthCurve() and hash(c) == hash(
        TendonForceLengthCurve())
    d = dataclasses.replace(c, strain_at_one_norm_force=0.1)
    assert d.stiffness_at_one_norm_force_in_use == pytest.approx(13.75)


@pytest.mark.parametrize("factory, match", [
    (lambda: ActiveForceLengthCurve(shallow_ascending_slope=5.0),
     "shallow_ascending_slope"),
    (lambda: ActiveForceLengthCurve(min_norm_active_fiber_length=-0.1),
     "min_norm_active_fiber_length"),
    (lambda: ActiveForceLengthCurve(max_norm_active_fiber_length=0.9),
     "max_norm_active_fiber_length"),
    (lambda: ActiveForceLengthCurve(minimum_value=-0.1), "minimum_value"),
    (lambda: FiberForceLengthCurve(strain_at_one_norm_force=-0.1),
     "strain_at_one_norm_force"),
    (lambda: FiberForceLengthCurve(0.0, 0.7, 0.2, 1.0, 0.5),
     "stiffness_at_one_norm_force"),
    (lambda: FiberForceLengthCurve(0.0, 0.7, 0.2), "all be set"),
    (lambda: ForceVelocityCurve(max_eccentric_velocity_force_multiplier=1.0),
     "max_eccentric_velocity_force_multiplier"),
    (lambda: ForceVelocityCurve(isometric_slope=0.5), "isometric_slope"),
    (lambda: ForceVelocityCurve(concentric_curviness=1.5), "concentric_curviness"),
    (lambda: TendonForceLengthCurve(strain_at_one_norm_force=0.0),
     "strain_at_one_norm_force"),
    (lambda: TendonForceLengthCurve(0.049, 28.0, 1.0, 0.5),
     "norm_force_at_toe_end"),
    (lambda: TendonForceLengthCurve(0.049, 28.0, None, 0.5), "all be set"),
])
def test_out_of_range_parameters_raise(factory, match):
    with pytest.raises(ValueError, match=match):
        factory()
