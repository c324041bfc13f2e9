"""The surface estimators (valter.estimation): the cylinder's misplacement fit, the local
along-track fit and the latency prediction, from surface points alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from valter.estimation import CylinderModel, CylinderSurface, fit_cylinder, make_estimator
from valter.estimation.latency import standoff_prediction
from valter.workpiece import Cylinder

NOMINAL = Cylinder((500.0, 150.0, 200.0), (0, 0, 1), 40.0, 200.0)


def ring_points(part: Cylinder, heights, per_ring: int = 120, noise: float = 0.0, seed: int = 0):
    """Points where radial beams from 20 mm outside the NOMINAL surface meet ``part``."""
    rng = np.random.default_rng(seed)
    out = []
    for h in heights:
        for a in np.radians(np.linspace(-170, 170, per_ring)):
            radial = np.array([math.cos(a), math.sin(a), 0.0])
            origin = NOMINAL.base_mm + (0, 0, h) + 60.0 * radial
            hit = part.intersect(origin, -radial)
            assert hit is not None
            out.append(hit.point_mm - radial * noise * rng.standard_normal())
    return np.array(out)


@pytest.mark.parametrize(("offset", "tilt"), [((3, 0, 0), (0, 1)), ((5, -2, 0), (3, -1))])
def test_the_fit_recovers_the_misplacement_within_its_uncertainty(offset, tilt) -> None:
    true = NOMINAL.displaced(offset, tilt)
    points = ring_points(true, [30, 80, 130, 180], noise=0.02, seed=1)
    fit = fit_cylinder(CylinderModel(NOMINAL), points, 0.02)
    # the true axis at the nominal base height, and its slopes
    base = true.base_mm + true.axis * (NOMINAL.base_mm[2] - true.base_mm[2]) / true.axis[2]
    slope = true.axis[:2] / true.axis[2]
    got = fit.x
    assert got[0:2] == pytest.approx(base[:2] - NOMINAL.base_mm[:2], abs=0.02)
    assert got[2:4] == pytest.approx(slope, abs=2e-4)
    assert got[4] == pytest.approx(0.0, abs=0.01)
    assert np.all(fit.sigma < 0.01)
    assert np.sqrt(np.mean(fit.residuals_mm**2)) == pytest.approx(0.02, rel=0.15)


def test_one_ring_hardly_observes_the_slopes() -> None:
    """One ring sees a tilted axis only through the ellipse of its cut (second order): with
    0.2 mm of point noise the slopes stay uncertain to several tenths of a degree, the
    slopes' error moves the axis at the base, not at the ring."""
    true = NOMINAL.displaced((3, 0, 0), (0, 1))
    model = CylinderModel(NOMINAL)
    one = fit_cylinder(model, ring_points(true, [50], noise=0.2, seed=3), 0.2)
    four = fit_cylinder(model, ring_points(true, [30, 80, 130, 180], noise=0.2, seed=3), 0.2)
    assert math.degrees(one.sigma[2]) > 0.3
    assert math.degrees(four.sigma[2]) < 0.02


def test_estimated_normal_matches_the_true_part_after_the_fit() -> None:
    true = NOMINAL.displaced((3, 0, 0), (0, 1))
    est = CylinderSurface(NOMINAL, 0.02, refit_every=1)
    for p in ring_points(true, [30, 80, 130], noise=0.02):
        est.add(p)
    est.update()
    for a in (-120.0, 0.0, 45.0, 170.0):
        radial = np.array([math.cos(math.radians(a)), math.sin(math.radians(a)), 0.0])
        origin = NOMINAL.base_mm + (0, 0, 100) + 60.0 * radial
        truth = true.intersect(origin, -radial)
        n = est.normal(origin, -radial)
        assert n is not None and truth is not None
        assert math.degrees(math.acos(min(1.0, float(n @ truth.normal)))) < 0.1
        assert est.range_mm(origin, -radial) == pytest.approx(truth.distance_mm, abs=0.02)


def fitted_on_other_rings() -> CylinderSurface:
    """An estimator fitted to two rings of the nominal part, then not refitted."""
    est = CylinderSurface(NOMINAL, 0.02, refit_every=1)
    for p in ring_points(NOMINAL, [30, 170]):
        est.add(p)
    est.update()
    assert est.ready
    est.refit_every = 10**9
    return est


def test_the_local_fit_follows_a_bump_along_the_ring() -> None:
    """A bump the rigid fit cannot take: the residual's along-track slope turns the normal."""
    est = fitted_on_other_rings()
    bump = lambda arc: 0.5 * math.exp(-0.5 * (arc / 10.0) ** 2)  # noqa: E731  0.5 mm, 40 mm wide
    r = NOMINAL.radius_mm
    for a in np.linspace(-40.0, -3.0, 80):  # along the ring up to 3 deg before the probe
        arc = math.radians(a) * r
        radial = np.array([math.cos(math.radians(a)), math.sin(math.radians(a)), 0.0])
        est.add(NOMINAL.base_mm + (0, 0, 100) + (r + bump(arc)) * radial)
    a = 0.0
    radial = np.array([1.0, 0.0, 0.0])
    origin = NOMINAL.base_mm + (0, 0, 100) + 60.0 * radial
    n = est.normal(origin, -radial)
    assert n is not None
    arc = math.radians(a) * r
    slope = -arc / 100.0 * bump(arc)  # d bump / d arc at the probe: 0 at the crest
    tangent = np.array([0.0, 1.0, 0.0])
    assert float(n @ tangent) == pytest.approx(-slope, abs=0.015)  # one-sided window
    # before the crest, the slope is that of the bump
    est2 = fitted_on_other_rings()
    for a in np.linspace(-40.0, -15.0, 60):
        arc = math.radians(a) * r
        radial = np.array([math.cos(math.radians(a)), math.sin(math.radians(a)), 0.0])
        est2.add(NOMINAL.base_mm + (0, 0, 100) + (r + bump(arc)) * radial)
    a = -12.0
    radial = np.array([math.cos(math.radians(a)), math.sin(math.radians(a)), 0.0])
    origin = NOMINAL.base_mm + (0, 0, 100) + 60.0 * radial
    n = est2.normal(origin, -radial)
    arc = math.radians(a) * r
    slope = -arc / 100.0 * bump(arc)
    tangent = np.array([-math.sin(math.radians(a)), math.cos(math.radians(a)), 0.0])
    assert float(n @ tangent) == pytest.approx(-slope, abs=0.01)
    assert abs(slope) > 0.02  # the test means something: over 1 deg of slope


def test_no_estimator_and_bad_names() -> None:
    none = make_estimator("none", NOMINAL)
    assert none.normal(np.zeros(3), np.array([1.0, 0, 0])) is None
    assert make_estimator("auto", NOMINAL).name == "cylinder"
    assert make_estimator("auto", None).name == "none"
    with pytest.raises(ValueError, match="allowed: none, cylinder"):
        make_estimator("oracle", NOMINAL)


def test_prediction_without_a_model_subtracts_the_offsets_in_flight() -> None:
    beam = np.array([-1.0, 0.0, 0.0])
    origin = np.array([560.0, 150.0, 300.0])
    none = make_estimator("none", None)
    # 0.3 mm towards the surface in flight: the standoff will be 0.3 mm shorter; motion
    # along the beam (pose noise) is left out
    ahead = (origin + np.array([0.5, 2.0, 0.0]), beam)
    got = standoff_prediction(none.range_mm, (origin, beam), ahead, np.array([-0.3, 0, 0]))
    assert got == pytest.approx(-0.3)


def test_prediction_with_the_model_adds_the_range_change_across_the_beam() -> None:
    est = CylinderSurface(NOMINAL, 0.02, refit_every=1)
    for p in ring_points(NOMINAL.displaced((3, 0, 0)), [30, 80, 130]):
        est.add(p)
    est.update()
    assert est.ready
    a = math.radians(40.0)
    radial = np.array([math.cos(a), math.sin(a), 0.0])
    origin = NOMINAL.base_mm + (0, 0, 100) + 60.0 * radial
    tangent = np.array([-math.sin(a), math.cos(a), 0.0])
    ahead = (origin + 2.0 * tangent, -radial)
    got = standoff_prediction(est.range_mm, (origin, -radial), ahead, np.zeros(3))
    true = NOMINAL.displaced((3, 0, 0))
    expected = (
        true.intersect(origin + 2.0 * tangent, -radial).distance_mm
        - true.intersect(origin, -radial).distance_mm
    )
    assert abs(expected) > 0.05
    assert got == pytest.approx(expected, abs=0.005)


def test_aim_points_at_the_fitted_axis() -> None:
    """Turning the beam onto the normal where it hits a convex part now overshoots; the
    aim is the direction from the beam's origin perpendicular onto the fitted axis."""
    true = NOMINAL.displaced((3, 0, 0), (0, 1))
    est = CylinderSurface(NOMINAL, 0.02, refit_every=1, min_local=10**9)
    for p in ring_points(true, [30, 80, 130], noise=0.02):
        est.add(p)
    est.update()
    origin = NOMINAL.base_mm + np.array([0.0, 60.0, 100.0])
    beam = np.array([0.0, -1.0, 0.0])  # nominal radial: 4 deg off the true normal here
    aim = est.aim(origin, beam)
    hit = true.intersect(origin, aim)
    assert hit is not None
    assert math.degrees(math.acos(min(1.0, -float(aim @ hit.normal)))) < 0.05
    normal, same_aim = est.normal_and_aim(origin, beam)  # one normal for both answers
    assert np.array_equal(same_aim, aim) and np.array_equal(normal, est.normal(origin, beam))


@pytest.mark.parametrize("delay", [1, 2])
@pytest.mark.parametrize("gain", [0.44, 0.7])
def test_the_predicted_standoff_law_is_stable_with_delay(delay: int, gain: float) -> None:
    """A scalar loop: the surface steps by 1 mm; the probe moves along the beam by gain x
    the predicted error each cycle; a move shows in the measurement ``delay`` cycles after
    it is sent. With the prediction the error decays without oscillation; without it, at
    two cycles of delay and gain 0.7, it rings."""
    none = make_estimator("none", None)
    beam = np.array([-1.0, 0.0, 0.0])

    def run(predict: bool) -> np.ndarray:
        sent: list[float] = []  # moves along the beam, mm
        errors = []
        for _ in range(60):
            applied = sum(sent[: max(0, len(sent) - delay + 1)])
            measured = 1.0 - applied  # standoff error: the surface 1 mm further
            in_flight = sum(sent[max(0, len(sent) - delay + 1) :])
            origin = np.zeros(3)
            ahead = standoff_prediction(
                none.range_mm, (origin, beam), (origin, beam), in_flight * beam
            )
            e = measured + (ahead if predict else 0.0)
            sent.append(gain * e)
            errors.append(measured)
        return np.array(errors)

    predicted = run(True)
    assert abs(predicted[-1]) < 1e-6
    assert np.all(np.diff(predicted) <= 1e-12)  # monotone: no overshoot
    if delay == 2 and gain == 0.7:
        plain = run(False)
        assert plain.min() < -0.05  # overshoots without the prediction


def _dithered_run(lead: int, misalignment: float, gain: float, told: float) -> float:
    """The beam's final incidence (deg) about the dither's axis: the aim law pulls the
    offset d from the aim back by ``gain`` d each cycle, the dither is told ``told`` as
    the gain (eq. S9b); the reply to request k applies in cycle k + lead."""
    from valter.estimation.dither import AmplitudeDither

    dither = AmplitudeDither()
    n = 400
    d = [0.0] * (n + lead + 1)  # offset from the aim in effect in each cycle
    for k in range(n):
        incidence = misalignment + d[k]
        dither.observe(k, math.exp(-0.5 * (incidence / 6.0) ** 2), lead)
        change = dither.command(k, lead, told)
        d[k + lead] = d[k + lead - 1] + change - gain * d[k]
    return misalignment + d[n]


@pytest.mark.parametrize("lead", [1, 2])
@pytest.mark.parametrize("misalignment", [1.0, -1.5])
def test_the_amplitude_dither_finds_normal_incidence(lead: int, misalignment: float) -> None:
    """Extremum seeking on log amplitude (eq. S9) with the beam model of the probe (P1):
    beside an aim law of gain 0.44 that pulls the beam back to the aim, the offset it holds
    (S9b) converges to the one that cancels the misalignment it cannot see the sign of,
    demodulated with the cycle the sample was taken in."""
    from valter.estimation.dither import AMPLITUDE_DEG

    final = _dithered_run(lead, misalignment, 0.44, 0.44)
    assert abs(final) < AMPLITUDE_DEG + 0.1  # within the dither's own swing of normal
    assert abs(final) < 0.4 * abs(misalignment)


def test_without_holding_its_offset_the_search_is_undone_by_the_aim_law() -> None:
    """The reason for S9b's last term: a search that only adds its steps is taken back
    out by the aim law at its own rate and leaves most of the misalignment."""
    assert abs(_dithered_run(1, 1.0, 0.44, 0.0)) > 0.7
