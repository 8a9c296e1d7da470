"""perception.geometry.fitting: the robust Gauss-Newton loop, outlier rejection and the circle fit."""

from __future__ import annotations

import numpy as np
import pytest

from perception.geometry import GeometryError, fit_circle_xy, reject_outliers, robust_gauss_newton
from perception.geometry.fitting import MAD_TO_SIGMA, robust_sigma


def _line_model(x: np.ndarray, y: np.ndarray):
    """Residuals and Jacobian of y = a x + b at parameters (a, b)."""
    return lambda p: (p[0] * x + p[1] - y, np.column_stack([x, np.ones_like(x)]))


def test_robust_sigma_is_a_normals_sigma_from_the_median_absolute_deviation():
    deviations = np.abs(np.random.default_rng(0).normal(0.0, 0.02, 200_000))
    assert robust_sigma(deviations, 0.0) == pytest.approx(0.02, rel=0.01)
    assert robust_sigma(deviations, 0.5) == 0.5  # the floor
    assert MAD_TO_SIGMA == pytest.approx(1 / 0.6745, rel=1e-3)


def test_robust_gauss_newton_ignores_gross_outliers():
    """A line through 200 points with 1 mm noise, 20 of them 30 cm off: the trimmed fit finds the line, which
    plain least squares misses by centimetres."""
    rng = np.random.default_rng(1)
    x = rng.uniform(0.0, 1.0, 200)
    y = 0.3 * x + 0.1 + rng.normal(0.0, 0.001, 200)
    y[:20] += 0.3
    p, residuals = robust_gauss_newton(_line_model(x, y), np.zeros(2), iterations=10)
    assert np.allclose(p, [0.3, 0.1], atol=0.002)
    assert np.abs(residuals[:20]).min() > 0.29 and np.median(np.abs(residuals[20:])) < 0.002
    plain, *_ = np.linalg.lstsq(np.column_stack([x, np.ones_like(x)]), y, rcond=None)
    assert np.abs(plain - [0.3, 0.1]).max() > 0.01


def test_robust_gauss_newtons_first_step_fits_the_given_points_alone():
    """With the outliers alone kept at the start, the first step fits them; the trim then keeps the line."""
    rng = np.random.default_rng(2)
    x = rng.uniform(0.0, 1.0, 200)
    y = 0.3 * x + 0.1 + rng.normal(0.0, 0.001, 200)
    y[:20] += 0.3
    start = np.zeros(200, dtype=bool)
    start[:20] = True
    p, _ = robust_gauss_newton(_line_model(x, y), np.zeros(2), start, iterations=1)
    assert p[1] == pytest.approx(0.4, abs=0.002)


def test_robust_gauss_newton_raises_when_the_trim_keeps_too_few_points():
    x = np.linspace(0.0, 1.0, 50)
    y = np.random.default_rng(3).normal(0.0, 1.0, 50)  # no line at all
    with pytest.raises(GeometryError, match="kept 40"):
        robust_gauss_newton(_line_model(x, y), np.zeros(2), iterations=5, trim=0.1, min_kept=40, too_few="kept 40")


def test_reject_outliers_drops_the_far_points():
    pts = np.random.default_rng(2).normal(0, 0.01, (500, 3))
    pts[:5] += 1.0
    assert np.abs(reject_outliers(pts, 4.0)).max() < 0.2


def test_reject_outliers_keeps_the_cloud():
    pts = np.random.default_rng(2).normal(0, 0.01, (500, 3))
    pts[:5] += 1.0
    assert len(reject_outliers(pts, 4.0)) >= 490


def test_circle_fit_on_a_noisy_half_arc_with_outliers():
    rng = np.random.default_rng(1)
    ang = rng.uniform(-0.2, np.pi + 0.2, 400)
    centre, r = np.array([0.11, 0.52]), 0.031
    pts = np.column_stack([centre + r * np.column_stack([np.cos(ang), np.sin(ang)]), np.zeros(400)])
    pts[:, :2] += rng.normal(0, 0.0005, (400, 2))
    pts[:10, :2] += 0.05  # outliers
    c, rad = fit_circle_xy(pts)
    assert np.linalg.norm(c - centre) < 1e-3
    assert abs(rad - r) < 1e-3


def test_circle_fit_ignores_a_cluster_of_foreign_points_on_one_side():
    """A learned bottle mask that spills onto a tool beside it adds a streak of points 3-15 cm off the axis on
    one side (learned episode seed 15: 121 of 2202 points, which dragged the fit 2.8 cm away; here the least-
    squares start with trimming lands half a metre off)."""
    rng = np.random.default_rng(2)
    ang = rng.uniform(-0.2, np.pi + 0.2, 400)
    centre, r = np.array([-0.21, 0.47]), 0.031
    arc = centre + r * np.column_stack([np.cos(ang), np.sin(ang)]) + rng.normal(0, 0.0005, (400, 2))
    t = rng.uniform(0.03, 0.15, 30)  # along a tool's handle, which runs away from the bottle
    foreign = centre + np.column_stack([t, 0.3 * t + 0.01]) + rng.normal(0, 0.003, (30, 2))
    pts = np.column_stack([np.vstack([arc, foreign]), np.zeros(430)])
    c, rad = fit_circle_xy(pts)
    assert np.linalg.norm(c - centre) < 1e-3
    assert abs(rad - r) < 1e-3


def test_circle_fit_of_collinear_points_is_a_geometry_error():
    with pytest.raises(GeometryError, match="collinear"):
        fit_circle_xy(np.column_stack([np.linspace(0, 1, 20), np.zeros(20), np.zeros(20)]))
