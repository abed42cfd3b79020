"""Closest point on an ellipsoid surface against brute-force sampling of the surface."""
import numpy as np
import pytest

from pmaf_drake.planning.ellipsoid import closest_point, is_sphere, sphere_closest_point


def _surface_samples(center, radii, n_theta=300, n_phi=600):
    th = np.linspace(0.0, np.pi, n_theta)
    ph = np.linspace(0.0, 2 * np.pi, n_phi, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    u = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1).reshape(-1, 3)
    return center + u * radii


def _brute(p, center, radii):
    s = _surface_samples(center, radii)
    d = np.linalg.norm(s - p, axis=1)
    return d.min(), s[np.argmin(d)]


@pytest.mark.parametrize("radii", [(0.3, 0.1, 0.2), (0.05, 0.4, 0.15), (0.2, 0.2, 0.05)])
def test_closest_point_matches_brute_force_outside_and_inside(radii):
    rng = np.random.default_rng(1)
    center = np.array([0.2, -0.1, 0.7])
    radii = np.array(radii)
    pts = center + rng.uniform(-1.0, 1.0, size=(12, 3)) * radii * 2.0
    pts = np.vstack([pts, center + 0.3 * radii * rng.uniform(-1, 1, size=(6, 3))])  # inside points
    x, sd, n = closest_point(pts, center, radii)
    for p, xi, sdi, ni in zip(pts, x, sd, n):
        inside = np.sum(((p - center) / radii) ** 2) < 1.0
        dmin, _ = _brute(p, center, radii)
        # Newton's point is on the surface ...
        assert np.sum(((xi - center) / radii) ** 2) == pytest.approx(1.0, abs=1e-9)
        # ... at least as close as every sample, and not farther than sampling resolution allows
        assert abs(sdi) <= dmin + 1e-9
        assert abs(sdi) >= dmin - 4e-3
        assert (sdi < 0) == inside
        assert np.linalg.norm(ni) == pytest.approx(1.0)
        # optimality: p - x is parallel to the surface normal
        r = p - xi
        if np.linalg.norm(r) > 1e-9:
            assert np.linalg.norm(np.cross(r / np.linalg.norm(r), ni)) < 1e-6


def test_centre_and_symmetry_plane_points_are_handled():
    center = np.zeros(3)
    radii = np.array([0.3, 0.2, 0.1])
    x, sd, _ = closest_point(center, center, radii)  # centre: nearest surface along the smallest axis
    assert sd == pytest.approx(-0.1, abs=1e-6)
    assert abs(x[2]) == pytest.approx(0.1, abs=1e-6)
    p = np.array([0.05, 0.0, 0.0])  # on two symmetry planes, inside
    x, sd, _ = closest_point(p, center, radii)
    dmin, _ = _brute(p, center, radii)
    assert abs(sd) == pytest.approx(dmin, abs=2e-3)


def test_sphere_special_case_agrees_with_closed_form():
    rng = np.random.default_rng(2)
    c = np.array([0.1, 0.2, 0.3])
    pts = c + rng.normal(size=(20, 3)) * 0.4
    x1, d1, n1 = closest_point(pts, c, np.full(3, 0.15))
    x2, d2, n2 = sphere_closest_point(pts, c, 0.15)
    np.testing.assert_allclose(d1, d2, atol=1e-10)
    np.testing.assert_allclose(x1, x2, atol=1e-10)
    np.testing.assert_allclose(n1, n2, atol=1e-10)
    assert is_sphere([[0.1, 0.1, 0.1], [0.1, 0.2, 0.1]]).tolist() == [True, False]


def test_vectorised_over_agents_and_obstacles():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(4, 1, 3))
    C = rng.normal(size=(1, 5, 3))
    R = rng.uniform(0.05, 0.3, size=(1, 5, 3))
    x, sd, n = closest_point(P, C, R)
    assert x.shape == (4, 5, 3) and sd.shape == (4, 5)
    for a in range(4):
        for o in range(5):
            _, s1, _ = closest_point(P[a, 0], C[0, o], R[0, o])
            assert sd[a, o] == pytest.approx(float(s1), abs=1e-12)
