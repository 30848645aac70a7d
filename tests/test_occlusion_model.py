"""Chapter 4 occlusion model, eq (4.1)–(4.11): known values, closed forms, kernels vs references."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import integrate

from navlit.occlusion import geometry as G, model as M

K = G.KITTI_K
CAR = np.array([[3.9, 1.6, 1.5]])


def one_car(centre=(0.5, 0.9, 20.0), yaw=0.3, dims=CAR):
    return np.array([centre], float), M.sigma_from_dimensions(dims, [yaw])


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_occupancy_is_098_at_mahalanobis_09_and_1_at_centre():
    m, S = one_car()
    P = np.linalg.inv(S[0])
    d = np.array([0.3, -0.2, 1.0])
    d *= np.sqrt(0.9 / (d @ P @ d))  # ζ = 0.9 exactly
    assert M.occupancy(m[0] + d, m, S)[0] == pytest.approx(0.98, abs=1e-12)
    assert M.occupancy(m[0], m, S)[0] == pytest.approx(1.0, abs=1e-15)
    assert M.occupancy(m[0] + d * np.sqrt(1 / 0.9), m, S)[0] == pytest.approx(0.5, abs=1e-12)
    assert M.K_OCC == pytest.approx(10 * np.log(49))


def test_sigma_from_dimensions_axes_and_volume():
    S = M.sigma_from_dimensions([[4.0, 2.0, 1.0]], [0.0], scale=1.0)[0]
    np.testing.assert_allclose(S, np.diag([1.0, 0.25, 4.0]))  # (w/2)², (h/2)², (l/2)² on x, y, z
    Sv = M.sigma_from_dimensions(CAR, [0.7], scale=M.VOLUME_SCALE)[0]
    assert 4 / 3 * np.pi * np.sqrt(np.linalg.det(Sv)) == pytest.approx(CAR.prod())
    # yaw rotates the long axis to (sin ω, 0, cos ω)
    w = 0.7
    axis = np.array([np.sin(w), 0, np.cos(w)])
    ev, vec = np.linalg.eigh(Sv)
    assert abs(vec[:, -1] @ axis) == pytest.approx(1.0)


def test_gradient_matches_finite_differences(rng):
    m, S = one_car()
    p = m[0] + rng.normal(0, 0.8, (5, 3))
    g = M.occupancy_gradient(p, m, S)[:, 0]
    h = 1e-6
    fd = np.stack([(M.occupancy(p + h * e, m, S) - M.occupancy(p - h * e, m, S))[:, 0] / (2 * h) for e in np.eye(3)], 1)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-8)


def test_reflection_integrates_to_one_through_the_centre_and_less_elsewhere():
    m, S = one_car()
    central = unit(m)
    lam, w = M.reflection_nodes(central, m, S, n=32)
    assert w.sum() == pytest.approx(1.0, abs=1e-6)
    # the nodes integrate the pointwise density of eq (4.4)
    grid = np.linspace(1, 40, 400001)
    dens = M.reflection_density(central, grid, m, S)
    assert np.trapezoid(dens[0, 0], grid) == pytest.approx(1.0, abs=1e-5)
    offsets = unit(central + np.array([[0.0, 0, 0], [0.01, 0, 0], [0.03, 0.01, 0], [0.2, 0, 0]]))
    mass = M.reflection_nodes(offsets, m, S, n=64)[1].sum(-1)[:, 0]
    assert np.all(np.diff(mass) <= 1e-9) and mass[-1] == 0.0
    # the density is zero on the far (exiting) half of the ellipsoid
    A, ls, _ = M.ray_quadratic(central, m, S)
    assert np.all(dens[0, 0][grid > ls[0, 0]] == 0)


def test_transmission_closed_form_for_a_constant_occupancy_slab():
    a, b, f0 = 3.0, 7.5, 0.3
    lam = np.linspace(0.0, 10.0, 100001)
    f = np.where((lam >= a) & (lam <= b), f0, 0.0)
    T = M.transmission_from_occupancy(lam, f)
    closed = (1 - f0) ** np.clip(lam - a, 0, b - a)  # Beer–Lambert through the slab, eq (4.5)–(4.7)
    dl = lam[1] - lam[0]
    assert np.abs(T - closed).max() <= dl * abs(np.log(1 - f0))  # half a step at each edge
    # constant occupancy everywhere: exactly (1 - f0)^λ
    np.testing.assert_allclose(M.transmission_from_occupancy(lam, np.full_like(lam, f0)), (1 - f0) ** lam, rtol=1e-10)


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
def test_exact_transmission_matches_quadrature_and_reference(rng):
    m = np.array([[0.5, 0.9, 20.0], [-1.0, 0.8, 30.0], [2.0, 0.7, 26.0]])
    S = M.sigma_from_dimensions(np.repeat(CAR, 3, 0), [0.3, -0.2, 1.4])
    rays = unit(m[[0, 1, 2]] + rng.normal(0, 0.4, (3, 3)))
    lam = np.sort(rng.uniform(1, 45, (3, 12)), axis=1)
    T = M.transmission_exact(rays, lam, m, S)
    np.testing.assert_allclose(T, M.transmission_exact_ref(rays, lam, m, S), atol=2e-3)
    for j in range(3):
        for L in lam[j, ::4]:
            f = lambda g: np.log(max(1 - M.total_occupancy(g * rays[j], m, S), 1e-300))
            pts = sorted(z + d for z in m[:, 2] for d in (-3, -1.5, 0, 1.5, 3))
            val = integrate.quad(f, 0, L, points=[p for p in pts if p < L], limit=400)[0]
            assert T[j, list(lam[j]).index(L)] == pytest.approx(np.exp(val), rel=2e-3, abs=1e-12)
    assert np.all(np.diff(T, axis=1) <= 1e-12) and np.all((T >= 0) & (T <= 1))


def test_projected_conic_is_the_silhouette(rng):
    for centre, yaw in [((0.5, 0.9, 20.0), 0.3), ((3.0, 0.9, 8.0), 0.0), ((-4.0, 0.8, 35.0), np.pi / 2)]:
        m, S = one_car(centre, yaw)
        mu, Gam = M.project_ellipsoid(m, S, K)
        # points of the ζ = 1 surface project inside the conic, and the conic touches their outline
        L = np.linalg.cholesky(S[0])
        d = unit(rng.normal(size=(20000, 3)))
        uv = G.project(K, m[0] + d @ L.T)
        e = uv - mu[0]
        u = np.einsum("mi,ij,mj->m", e, np.linalg.inv(Gam[0]), e)
        assert u.max() <= 1 + 1e-9 and u.max() > 0.99


def test_approximate_transmission_is_close_to_exact_away_from_boundaries():
    """Away from the silhouette (conic value u ∉ [0.8, 1.25] and ray ζ_min ∉ [0.5, 1.5]) and more than
    two ellipsoid radii from the mean depth, eq (4.8) and eq (4.7) differ by less than 1e-3."""
    for centre, yaw in [((0.5, 0.9, 20.0), 0.0), ((3.0, 0.9, 8.0), 0.4), ((-4.0, 0.8, 35.0), np.pi / 2)]:
        m, S = one_car(centre, yaw)
        mu, Gam = M.project_ellipsoid(m, S, K)
        ev = np.sqrt(np.linalg.eigvalsh(Gam[0]).max())
        uu, vv = np.meshgrid(np.linspace(-2, 2, 31) * ev + mu[0, 0], np.linspace(-2, 2, 31) * ev + mu[0, 1])
        pix = np.c_[uu.ravel(), vv.ravel()]
        rays = M.pixel_rays(pix, K)
        lam = np.linspace(1, 60, 400)
        dT = np.abs(M.transmission_exact(rays, lam, m, S) - M.transmission_approx(pix, lam, m, S, K))
        e = pix - mu[0]
        u = np.einsum("mi,ij,mj->m", e, np.linalg.inv(Gam[0]), e)
        _, _, zmin = M.ray_quadratic(rays, m, S)
        _, _, nu, kd = M.approx_transmission_params(m, S, K)
        r = np.log(49) / kd[0]
        away = ((u < 0.8) | (u > 1.25)) & ((zmin[:, 0] < 0.5) | (zmin[:, 0] > 1.5))
        mask = away[:, None] & (np.abs(lam - nu[0]) > 2 * r)[None]
        assert mask.mean() > 0.3
        assert dT[mask].max() < 1e-3
        assert dT.max() > 0.5  # ... and they do differ inside the object (Fig 4.3)


def test_transmission_kernel_handles_overlap_and_matches_ref_on_random_scenes(rng):
    m = np.c_[rng.uniform(-3, 3, 4), rng.uniform(0.5, 1.0, 4), rng.uniform(10, 30, 4)]
    S = M.sigma_from_dimensions(np.repeat(CAR, 4, 0), rng.uniform(-1, 1, 4))
    rays = unit(np.c_[rng.uniform(-0.15, 0.15, 6), rng.uniform(0.0, 0.08, 6), np.ones(6)])
    lam = np.linspace(1, 40, 50)
    np.testing.assert_allclose(M.transmission_exact(rays, lam, m, S), M.transmission_exact_ref(rays, lam, m, S),
                               atol=3e-3)


def test_association_density_is_reflection_times_transmission():
    m, S = one_car()
    pix = G.project(K, m) + [[3.0, -2.0]]
    lam = np.linspace(15, 25, 200)
    a = M.association_density(pix, lam, m, S, K)
    rays = M.pixel_rays(pix, K)
    np.testing.assert_allclose(a, M.reflection_density(rays, lam, m, S) * M.transmission_approx(pix, lam, m, S, K)[:, None])
    ae = M.association_density(pix, lam, m, S, K, transmission="exact")
    assert np.trapezoid(ae[0, 0], lam) <= np.trapezoid(M.reflection_density(rays, lam, m, S)[0, 0], lam)


@settings(max_examples=20, deadline=None)
@given(x=st.floats(-5, 5), z=st.floats(6, 60), yaw=st.floats(-3.1, 3.1), du=st.floats(-40, 40), dv=st.floats(-30, 30))
def test_reflection_mass_is_a_probability(x, z, yaw, du, dv):
    m, S = one_car((x, 0.9, z), yaw)
    pix = G.project(K, m) + [[du, dv]]
    lam, w = M.reflection_nodes(M.pixel_rays(pix, K), m, S)
    assert np.all(w >= 0) and w.sum() <= 1 + 1e-6


def test_bad_input_raises_clear_errors():
    m, S = one_car()
    with pytest.raises(ValueError, match="positive definite"):
        M.occupancy(m[0], m, -S)
    with pytest.raises(ValueError, match="symmetric"):
        M.occupancy(m[0], m, S + np.array([[[0, 1, 0], [0, 0, 0], [0, 0, 0]]]))
    with pytest.raises(ValueError, match="empty"):
        M.occupancy(m[0], np.zeros((0, 3)), np.zeros((0, 3, 3)))
    with pytest.raises(ValueError, match="behind the camera"):
        G.project(K, [[0.0, 0.0, -1.0]])
    with pytest.raises(ValueError, match="front of the camera"):
        M.reflection_nodes(np.array([[0.0, 0.0, -1.0]]), m, S)
    with pytest.raises(ValueError, match="behind the camera plane"):
        M.project_ellipsoid([[0.0, 0.0, 1.0]], S, K)
    with pytest.raises(ValueError, match="unit"):
        M.transmission_exact(np.array([[0.0, 0.0, 2.0]]), [1.0], m, S)
    with pytest.raises(ValueError, match="dims"):
        M.sigma_from_dimensions([[3.9, -1.0, 1.5]], [0.0])
    with pytest.raises(ValueError, match="f must lie"):
        M.transmission_from_occupancy([0.0, 1.0], [0.0, 1.5])
    with pytest.raises(ValueError, match="transmission"):
        M.association_density([[600.0, 180.0]], [20.0], m, S, K, transmission="fast")


def test_exact_transmission_is_constant_beyond_the_objects_and_finite_at_huge_depths():
    means = np.array([[0.0, 1.0, 12.0], [2.0, 1.0, 20.0]])
    covs = M.sigma_from_dimensions([[4.0, 1.8, 1.5], [4.5, 1.9, 1.6]], [0.3, -0.4])
    rays = np.array([[0.0, 0.05, 1.0], [0.1, 0.05, 1.0]])
    rays /= np.linalg.norm(rays, axis=1)[:, None]
    T = M.transmission_exact(rays, np.array([40.0, 1e3, 1e9, 1.5e155]), means, covs)
    assert np.all(np.isfinite(T))
    np.testing.assert_allclose(T, T[:, :1].repeat(4, axis=1), rtol=1e-9, atol=0)
