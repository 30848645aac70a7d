"""Chapter 3 solver: noise-free rigs recovered exactly for every split, P3P agrees with OpenCV,
the essential-matrix path, Arun's method, root finding, batch = single, bad input."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from navlit import mutloc as M
from navlit.mutloc.geometry import random_rigs

SPLITS = [(2, 1), (1, 2), (3, 0), (0, 3), (2, 2), (3, 1), (1, 3), (3, 2), (2, 3)]


def closest(cands, R, t):
    return min(max(np.abs(c.R - R).max(), np.abs(c.t - t).max()) for c in cands)


@pytest.mark.parametrize("n_q,n_p", SPLITS)
def test_noise_free_rigs_recovered_for_every_split(n_q, n_p):
    rng = np.random.default_rng(100 * n_q + n_p)
    for _ in range(30):
        rig = M.random_rig(rng, n_q, n_p)
        cands = M.solve(*rig.args)
        assert closest(cands, rig.R, rig.t) < 1e-8
        errs = [c.error for c in cands]
        assert errs == sorted(errs)
        assert cands[0].error < 1e-12
        for c in cands:
            assert np.allclose(c.R @ c.R.T, np.eye(3), atol=1e-12) and np.linalg.det(c.R) == pytest.approx(1.0)
        if n_q + n_p >= 4:   # a fourth marker picks the true root
            assert max(np.abs(cands[0].R - rig.R).max(), np.abs(cands[0].t - rig.t).max()) < 1e-8


def test_two_two_falls_back_to_three_markers_when_one_is_occluded(rng):
    rig = M.random_rig(rng, 2, 2)
    for drop_q in (True, False):
        if drop_q:
            args = (rig.pts_q[:1], rig.pts_p, rig.uv_p[:1], rig.uv_q, rig.K_p, rig.K_q)
        else:
            args = (rig.pts_q, rig.pts_p[1:], rig.uv_p, rig.uv_q[1:], rig.K_p, rig.K_q)
        assert closest(M.solve(*args), rig.R, rig.t) < 1e-8


def test_zero_three_matches_opencv_p3p(rng):
    for _ in range(20):
        rig = M.random_rig(rng, 3, 0)
        ours = M.solve(*rig.args)
        n, rvecs, tvecs = cv2.solveP3P(rig.pts_q, rig.uv_p, rig.K_p, None, flags=cv2.SOLVEPNP_P3P)
        # OpenCV returns the pose of {q}'s points in camera p: p = R_cv q + t_cv, i.e. our inverse
        theirs = [M.invert(cv2.Rodrigues(r)[0], tv.ravel()) for r, tv in zip(rvecs, tvecs)]
        truth = closest(ours, rig.R, rig.t)
        assert truth < 1e-8
        # every OpenCV solution is one of ours (OpenCV keeps solutions we filter as duplicates)
        for R, t in theirs:
            if M.reprojection_error(R, t, *rig.args) < 1e-6:
                assert closest(ours, R, t) < 1e-6


@pytest.mark.parametrize("n_q,n_p", [(2, 3), (3, 2), (1, 4), (4, 1), (5, 0), (0, 5), (3, 3), (4, 3), (2, 5),
                                     (4, 4), (8, 0), (0, 8), (5, 6)])
def test_essential_matrix_path_recovers_pose(n_q, n_p):
    """Eq (3.30) on noise-free rigs: five-point (5-7 markers) or eight-point (8+). Tolerance 1e-8
    as for the triples: OpenCV's five-point solutions alone are accurate to ~1e-14 (median) with a
    tail to ~1e-7 (worst of 1600 rigs); after the Newton polish of the five epipolar equations the
    worst of 1600 rigs is ~2e-12 (``bench.essential_accuracy``), three orders inside 1e-8."""
    rng = np.random.default_rng(1000 + 10 * n_q + n_p)
    for _ in range(8 if n_q + n_p < 8 else 6):
        rig = M.random_rig(rng, n_q, n_p)
        cands = M.solve_essential(*rig.args)
        best = cands[0]
        assert np.abs(best.R - rig.R).max() < 1e-8 and np.abs(best.t - rig.t).max() < 1e-8
        assert [c.error for c in cands] == sorted(c.error for c in cands)
        for c in cands:
            assert np.linalg.det(c.R) == pytest.approx(1.0) and np.allclose(c.R @ c.R.T, np.eye(3), atol=1e-12)
        for method in ("essential", "auto"):   # solve(): eq (3.30) alone, or pooled with the triples
            got = M.solve(*rig.args, method=method)[0]
            assert np.abs(got.R - rig.R).max() < 1e-8 and np.abs(got.t - rig.t).max() < 1e-8


def test_essential_algorithms_and_needs_five_markers(rng):
    rig = M.random_rig(rng, 4, 4)
    for algorithm in ("five_point", "eight_point"):
        best = M.solve_essential(*rig.args, algorithm=algorithm)[0]
        assert np.abs(best.R - rig.R).max() < 1e-8
    with pytest.raises(ValueError, match="algorithm"):
        M.solve_essential(*rig.args, algorithm="seven_point")
    small = M.random_rig(rng, 2, 2)
    with pytest.raises(ValueError, match="at least 5"):
        M.solve_essential(*small.args)
    assert M.solve_essential(*small.args, strict=False) == []
    with pytest.raises(ValueError, match="at least 5"):
        M.solve(*small.args, method="essential")
    with pytest.raises(ValueError, match="at least 8"):
        M.solve_essential(*M.random_rig(rng, 3, 3).args, algorithm="eight_point")


def test_essential_marker_at_camera_centre_and_coplanar_fallback(rng):
    """A marker at its own camera's centre gives no epipolar equation (only the scale and eq 3.7
    use it); markers coplanar with their camera's centre make the five-point problem degenerate
    in that frame, and solve() falls back to the triples."""
    rig = M.random_rig(rng, 3, 3)
    pts_q = rig.pts_q.copy()
    pts_q[0] = 0.0
    uv_p = M.project(rig.K_p, (pts_q - rig.t) @ rig.R)
    args = (pts_q, rig.pts_p, uv_p, rig.uv_q, rig.K_p, rig.K_q)
    best = M.solve_essential(*args)[0]
    assert np.abs(best.R - rig.R).max() < 1e-8 and np.abs(best.t - rig.t).max() < 1e-8
    flat = M.random_rig(rng, 5, 0)
    pts = flat.pts_q * [1.0, 1.0, 0.0]            # five markers in the plane z = 0 through q's centre
    uv = M.project(flat.K_p, (pts - flat.t) @ flat.R)
    args = (pts, flat.pts_p, uv, flat.uv_q, flat.K_p, flat.K_q)
    assert M.solve_essential(*args) == []
    got = M.solve(*args, method="essential")[0]   # fell back to the three-marker subsets
    assert np.abs(got.R - flat.R).max() < 1e-8


def test_essential_with_noise_pooled_no_worse_than_triples():
    """σ = 1 px on 5-6 markers: eq (3.30) alone is exact without noise but less accurate with it
    (it uses the known marker positions only for the scale); pooled with the triples (the
    default), eq (3.7) picks a pose no worse on average than the triples alone (measured over
    1200 rigs: 2 % lower mean rotation error, the same translation error; the margin here
    covers the sampling error of 300 rigs)."""
    rng = np.random.default_rng(11)
    errs = {m: [] for m in ("triples", "auto", "essential")}
    for n_q, n_p in [(2, 3), (3, 2), (3, 3)]:
        for _ in range(100):
            rig = M.random_rig(rng, n_q, n_p)
            uv_p = rig.uv_p + rng.normal(scale=1.0, size=rig.uv_p.shape)
            uv_q = rig.uv_q + rng.normal(scale=1.0, size=rig.uv_q.shape)
            args = (rig.pts_q, rig.pts_p, uv_p, uv_q, rig.K_p, rig.K_q)
            ess = M.solve_essential(*args)
            tri = M.solve(*args, method="triples")
            auto = M.solve(*args)
            assert auto[0].error <= min(tri[0].error, ess[0].error if ess else np.inf) * (1 + 1e-12)
            for m, c in (("triples", tri[0]), ("auto", auto[0]), ("essential", ess[0] if ess else None)):
                if c is not None:
                    errs[m].append((M.rotation_error_deg(rig.R, c.R), M.translation_error(rig.t, c.t)))
    mean = {m: np.mean(v, axis=0) for m, v in errs.items()}
    assert np.all(mean["auto"] <= 1.02 * mean["triples"])
    assert len(errs["essential"]) >= 290 and np.all(np.isfinite(mean["essential"]))


def test_batch_equals_single_calls():
    rng = np.random.default_rng(7)
    r = random_rigs(rng, 40, 2, 2)
    sol = M.solve_batch(r["pts_q"], r["pts_p"], r["uv_p"], r["uv_q"], r["K_p"], r["K_q"])
    assert sol.ok.all()
    for i in range(40):
        single = M.solve(r["pts_q"][i], r["pts_p"][i], r["uv_p"][i], r["uv_q"][i], r["K_p"], r["K_q"])
        assert len(single) == sol.count[i]
        np.testing.assert_allclose(sol.R[i, 0], single[0].R, atol=1e-12)
        np.testing.assert_allclose(sol.t[i, 0], single[0].t, atol=1e-12)
        np.testing.assert_allclose(sol.best_R[i], r["R"][i], atol=1e-8)
    assert np.all(np.isinf(sol.error[np.arange(sol.error.shape[1]) >= sol.count[:, None]]))


def test_batch_with_per_problem_intrinsics_and_determinism(rng):
    Ks = np.stack([M.intrinsics(f) for f in (500.0, 700.0, 900.0)])
    rigs = [M.random_rig(np.random.default_rng(i), 2, 1, K_p=K, K_q=K) for i, K in enumerate(Ks)]
    stack = [np.stack([getattr(g, a) for g in rigs]) for a in ("pts_q", "pts_p", "uv_p", "uv_q")]
    a = M.solve_batch(*stack, Ks, Ks)
    b = M.solve_batch(*stack, Ks, Ks)
    assert np.array_equal(a.R, b.R, equal_nan=True) and np.array_equal(a.count, b.count)
    for i, g in enumerate(rigs):
        assert min(np.abs(a.R[i, k] - g.R).max() for k in range(a.count[i])) < 1e-8


def test_noisy_four_markers_close_and_refinement_lowers_eq37():
    rng = np.random.default_rng(3)
    rig = M.random_rig(rng, 2, 2, distance=(1.0, 1.5))
    uv_p = rig.uv_p + rng.normal(scale=1.0, size=rig.uv_p.shape)
    uv_q = rig.uv_q + rng.normal(scale=1.0, size=rig.uv_q.shape)
    args = (rig.pts_q, rig.pts_p, uv_p, uv_q, rig.K_p, rig.K_q)
    plain = M.solve(*args)[0]
    refined = M.solve(*args, refine=True)[0]
    assert refined.error <= plain.error
    assert M.translation_error(rig.t, refined.t) < 0.2


def test_root_filter_can_leave_no_valid_root(rng):
    rig = M.random_rig(rng, 2, 1)
    far = rig.pts_p * 0 + [0.0, 0.0, -50.0]   # eq (3.25): ranges must exceed ‖p₃‖ = 50 m
    R, t = rig.R, rig.t
    uv_q = M.project(rig.K_q, far @ R.T + t + [0, 0, 60.0])
    with pytest.raises(M.NoValidRootError):
        M.solve(rig.pts_q, far, rig.uv_p, uv_q, rig.K_p, rig.K_q)
    assert not issubclass(M.NoValidRootError, ValueError)


def test_reprojection_error_is_zero_at_truth_and_infinite_behind(rng):
    rig = M.random_rig(rng, 2, 2)
    assert M.reprojection_error(rig.R, rig.t, *rig.args) < 1e-16
    assert M.reprojection_error(rig.R, -rig.t, *rig.args) == np.inf


@pytest.mark.parametrize("bad,match", [
    (dict(pts_q=np.zeros((2, 2))), "pts_q must have shape"),
    (dict(uv_p=np.zeros((3, 2))), "uv_p must have shape"),
    (dict(uv_q=np.array([[np.nan, 1.0]])), "uv_q must be finite"),
    (dict(pts_q=np.full((2, 3), np.inf)), "pts_q must be finite"),
    (dict(K_p=np.zeros((3, 3))), "K_p"),
    (dict(K_q=np.eye(2)), "K_q must be 3x3"),
    (dict(K_p=np.diag([-700.0, 700.0, 1.0])), "positive focal"),
    (dict(pts_q=np.array([[0.1, 0.0, 0.0], [0.1, 0.0, 0.0]])), "coincide"),
    (dict(uv_p=np.array([[400.0, 300.0], [400.0, 300.0]])), "same pixel"),
])
def test_bad_input_raises_value_error(bad, match, rng):
    rig = M.random_rig(rng, 2, 1)
    kw = dict(pts_q=rig.pts_q, pts_p=rig.pts_p, uv_p=rig.uv_p, uv_q=rig.uv_q, K_p=rig.K_p, K_q=rig.K_q)
    kw.update(bad)
    with pytest.raises(ValueError, match=match):
        M.solve(**kw)


def test_too_few_and_collinear_markers(rng):
    rig = M.random_rig(rng, 2, 1)
    with pytest.raises(ValueError, match="at least 3"):
        M.solve(rig.pts_q, np.zeros((0, 3)), rig.uv_p, np.zeros((0, 2)), rig.K_p, rig.K_q)
    line = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]])
    with pytest.raises(ValueError, match="collinear"):
        M.solve(line, np.zeros((0, 3)), [[100, 100], [200, 110], [300, 130]], np.zeros((0, 2)), rig.K_p, rig.K_q)
    with pytest.raises(ValueError, match="behind"):
        M.project(rig.K_p, [[0.0, 0.0, -1.0]])
    with pytest.raises(ValueError, match="method"):
        M.solve(*rig.args, method="magic")


# ---------------------------------------------------------------------------------------------
# absolute orientation and roots


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(3, 7))
def test_arun_matches_reference_and_is_a_rotation(seed, m):
    rng = np.random.default_rng(seed)
    R = M.random_rotation(rng)
    if rng.uniform() < 0.5:
        R = R @ np.diag([1.0, 1.0, -1.0]) @ M.random_rotation(rng)   # include reflections as targets
    P = rng.normal(size=(m, 3))
    Q = P @ R.T + rng.normal(size=3) + 0.01 * rng.normal(size=(m, 3))
    R1, t1 = M.arun(P, Q)
    R2, t2 = M.arun_reference(P, Q)
    assert np.linalg.det(R1) == pytest.approx(1.0) and np.allclose(R1 @ R1.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R1, R2, atol=1e-9)
    np.testing.assert_allclose(t1, t2, atol=1e-9)


def test_arun_exact_on_three_points_and_rejects_collinear(rng):
    R, t = M.random_rotation(rng), rng.normal(size=3)
    P = rng.normal(size=(3, 3))
    R1, t1 = M.arun(P, P @ R.T + t)
    assert np.abs(R1 - R).max() < 1e-12 and np.abs(t1 - t).max() < 1e-12
    line = np.outer([0.0, 1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="collinear"):
        M.arun(line, line)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_real=st.integers(0, 8))
def test_real_roots_match_known_roots(seed, n_real):
    rng = np.random.default_rng(seed)
    roots = np.sort(rng.uniform(-5, 5, n_real))
    poly = np.poly(roots) if n_real else np.array([1.0])
    while len(poly) < 9:   # complex pairs fill up to degree 8
        a, b = rng.normal(), rng.uniform(0.5, 2.0)
        poly = np.polymul(poly, [1.0, -2 * a, a * a + b * b])
    coef = poly[::-1] * rng.uniform(0.5, 3.0)
    got = M.real_roots(coef)
    if np.min(np.diff(roots), initial=1.0) > 1e-3:
        assert len(got) == n_real
        np.testing.assert_allclose(got, roots, atol=1e-6)
        np.testing.assert_allclose(M.real_roots_reference(coef), roots, atol=1e-6)
    inside = M.real_roots(coef, 0.0, 2.0)
    assert np.all((inside >= 0) & (inside <= 2.0))


def test_real_roots_double_root_and_bad_input():
    np.testing.assert_allclose(M.real_roots([1.0, -2.0, 1.0]), [1.0])
    np.testing.assert_allclose(M.real_roots([4.0, 0.0, -5.0, 0.0, 1.0]), [-2, -1, 1, 2])   # (x²−1)(x²−4)
    with pytest.raises(ValueError):
        M.real_roots([1.0])
    with pytest.raises(ValueError):
        M.real_roots([1.0, np.nan])


def test_rotation_error_eq_3_31(rng):
    R = M.random_rotation(rng)
    from scipy.spatial.transform import Rotation
    D = Rotation.from_rotvec([0.0, 0.0, np.radians(7.0)]).as_matrix()
    assert M.rotation_error_deg(R, R @ D) == pytest.approx(7.0)
    assert M.rotation_error_deg(R, R) == pytest.approx(0.0, abs=1e-12)


def test_octic_inspection_contains_true_range(rng):
    rig = M.random_rig(rng, 2, 1)
    o = M.octic(*rig.args)
    gamma1 = np.linalg.norm(rig.R.T @ (rig.pts_q[0] - rig.t))
    assert o.template == "21" and o.lower <= gamma1 <= o.upper
    assert np.min(np.abs(o.roots - gamma1)) < 1e-8 * gamma1
    with pytest.raises(ValueError, match="exactly three"):
        M.octic(*M.random_rig(rng, 2, 2).args)
