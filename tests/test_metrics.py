import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from acoplan.metrics import (
    PathMetrics,
    curvature_stats,
    dedupe,
    discrete_curvature,
    geometry_metrics,
    path_length,
    resample_polyline,
    smoothness,
    turning_angles,
    turning_points,
)

L_PATH = np.array([[0.0, 0, 0], [100, 0, 0], [100, 100, 0]])


def circle(n, r, z=5.0):
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([r * np.cos(t), r * np.sin(t), np.full(n, z)])


def test_straight_line():
    p = np.column_stack([np.linspace(0, 30, 7), np.linspace(0, 40, 7), np.zeros(7)])
    assert path_length(p) == pytest.approx(50.0)
    assert smoothness(p) == pytest.approx(0.0, abs=1e-20)  # round-off only
    assert turning_points(p) == 0
    np.testing.assert_allclose(turning_angles(p), 0.0, atol=1e-12)
    np.testing.assert_allclose(discrete_curvature(p), 0.0, atol=1e-12)


def test_short_paths():
    assert path_length(np.zeros((0, 3))) == 0.0
    assert path_length([[1.0, 2, 3]]) == 0.0
    assert smoothness(L_PATH[:2]) == 0.0
    assert turning_angles(L_PATH[:2]).shape == (0,)
    assert curvature_stats(L_PATH[:2]) == (0.0, 0.0)


def test_l_shape():
    assert path_length(L_PATH) == pytest.approx(200.0)
    np.testing.assert_allclose(turning_angles(L_PATH), [np.pi / 2])
    assert turning_points(L_PATH) == 1
    assert smoothness(L_PATH) == pytest.approx((2 * (np.pi / 2) / 200) ** 2)
    # Circle through the three vertices has the hypotenuse as diameter.
    np.testing.assert_allclose(discrete_curvature(L_PATH), [2 / (100 * math.sqrt(2))])


def test_reversal_is_pi():
    p = [[0.0, 0, 0], [10, 0, 0], [3, 0, 0]]
    np.testing.assert_allclose(turning_angles(p), [np.pi])
    assert turning_points(p) == 1
    assert smoothness(p) == pytest.approx((2 * np.pi / 17) ** 2)
    np.testing.assert_allclose(discrete_curvature(p), [0.0])


def test_small_angle_accuracy():
    eps = 1e-7
    p = [[0.0, 0, 0], [1, 0, 0], [2, eps, 0]]
    assert turning_angles(p)[0] == pytest.approx(eps, rel=1e-6)


@pytest.mark.parametrize("n, r", [(64, 1.0), (500, 250.0), (2000, 3.5)])
def test_circle_curvature(n, r):
    kappa = discrete_curvature(circle(n, r))
    assert kappa.shape == (n - 2,)
    np.testing.assert_allclose(kappa, 1.0 / r, rtol=1e-3)
    kmax, kmean = curvature_stats(circle(n, r))
    assert kmax == pytest.approx(1 / r, rel=1e-3)
    assert kmean == pytest.approx(1 / r, rel=1e-3)


def test_duplicates_do_not_create_turns():
    p = np.array([[0.0, 0, 0], [50, 0, 0], [50, 0, 0], [100, 0, 0], [100, 0, 0]])
    q = dedupe(p)
    np.testing.assert_array_equal(q, [[0, 0, 0], [50, 0, 0], [100, 0, 0]])
    assert turning_points(p) == 0
    assert smoothness(p) == 0.0
    np.testing.assert_allclose(discrete_curvature(p), 0.0)
    dup_l = np.insert(L_PATH, 1, L_PATH[1], axis=0)
    np.testing.assert_allclose(turning_angles(dup_l), [np.pi / 2])
    assert smoothness(dup_l) == pytest.approx(smoothness(L_PATH))


def test_dedupe_keeps_endpoints_exactly():
    end = np.array([100.0, 0, 1e-10])
    p = np.array([[0.0, 0, 0], [100, 0, 0], end])
    q = dedupe(p)
    assert len(q) == 2
    np.testing.assert_array_equal(q[0], p[0])
    np.testing.assert_array_equal(q[-1], end)
    tiny = np.array([[1.0, 1, 1], [1, 1, 1 + 1e-12]])
    np.testing.assert_array_equal(dedupe(tiny), tiny)


def test_resample_keeps_vertices_and_spacing():
    p = np.array([[0.0, 0, 0], [10, 0, 0], [10, 7.5, 0], [10, 7.5, 0], [13, 7.5, 4]])
    out = resample_polyline(p, 2.0)
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert steps.max() <= 2.0 + 1e-12
    for v in p:
        assert np.any(np.all(out == v, axis=1))
    np.testing.assert_array_equal(out[0], p[0])
    np.testing.assert_array_equal(out[-1], p[-1])
    assert path_length(out) == pytest.approx(path_length(p))
    # 10 m -> 5 pieces, 7.5 m -> 4, 0 m -> 1, 5 m -> 3, plus the end point.
    assert len(out) == 5 + 4 + 1 + 3 + 1


def test_geometry_metrics():
    m = geometry_metrics(L_PATH)
    assert isinstance(m, PathMetrics)
    assert m.length_m == pytest.approx(200.0)
    assert m.turning_angle_sum_rad == pytest.approx(np.pi / 2)
    assert m.turning_angle_max_rad == pytest.approx(np.pi / 2)
    assert m.turning_points == 1
    assert m.n_points == 3
    assert m.max_curvature_per_m == pytest.approx(2 / (100 * math.sqrt(2)))
    d = m.to_dict()
    assert set(d) == {f for f in PathMetrics.__dataclass_fields__}
    assert d["smoothness"] == m.smoothness
    with pytest.raises(AttributeError):
        m.length_m = 0.0  # type: ignore[misc]
    m2 = geometry_metrics(L_PATH, curve_samples=circle(400, 20.0))
    assert m2.max_curvature_per_m == pytest.approx(1 / 20.0, rel=1e-3)
    assert m2.length_m == m.length_m


@pytest.mark.parametrize(
    "bad, msg",
    [
        (np.zeros((4, 2)), "shape"),
        (np.zeros(3), "shape"),
        (np.zeros((2, 3, 1)), "shape"),
        ([[0.0, 0, 0], [np.nan, 0, 0]], "non-finite"),
        ([[0.0, 0, 0], [np.inf, 0, 0]], "non-finite"),
    ],
)
@pytest.mark.parametrize(
    "fn", [path_length, dedupe, turning_angles, smoothness, discrete_curvature, geometry_metrics]
)
def test_validation(fn, bad, msg):
    with pytest.raises(ValueError, match=msg):
        fn(bad)


@pytest.mark.parametrize("spacing", [0.0, -1.0, np.nan, np.inf])
def test_resample_bad_spacing(spacing):
    with pytest.raises(ValueError, match="spacing_m"):
        resample_polyline(L_PATH, spacing)


def _rotation(angles):
    a, b, c = angles
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rx = np.array([[1, 0, 0], [0, np.cos(c), -np.sin(c)], [0, np.sin(c), np.cos(c)]])
    return rz @ ry @ rx


coords = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(
    path=st.integers(2, 12).flatmap(lambda n: arrays(float, (n, 3), elements=coords)),
    angles=st.tuples(*[st.floats(-np.pi, np.pi)] * 3),
    shift=arrays(float, 3, elements=coords),
    spacing=st.floats(0.5, 500.0),
)
def test_rigid_invariance_and_resample_length(path, angles, shift, spacing):
    moved = path @ _rotation(angles).T + shift
    length = path_length(path)
    assert path_length(moved) == pytest.approx(length, rel=1e-9, abs=1e-6)
    out = resample_polyline(path, spacing)
    assert path_length(out) == pytest.approx(length, rel=1e-9, abs=1e-6)
    if len(out) > 1:
        assert np.linalg.norm(np.diff(out, axis=0), axis=1).max() <= spacing * (1 + 1e-9)
