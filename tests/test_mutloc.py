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


# Found among 10^6 random P3P rigs (navlit.mutloc.geometry.random_rigs, seeds 1000-1009): the 33
# where the solver before the near-double-root fixes had no candidate within 1e-6 of the truth.
# In all 33 the true gamma_1 is within 4 % (median 1e-5) of its law-of-sines bound.
HARD_P3P = [   # P3P rigs (K = intrinsics()) where the solver before the fix found no pose within 1e-6
    dict(pts_q=[[-0.12092193767543358, 0.051647354783194765, -0.025154234267631984], [-0.029602738434107434, -0.028896239020059222, -0.01725796923747966], [0.08279031485184984, -0.26515177487912606, -0.007172043087206453]],
         uv_p=[[523.0434789044173, 363.3447052579179], [502.0666398495047, 345.6204228704525], [475.57432594101266, 292.9292780528709]],
         R=[[-0.9996245112057509, 0.023133800735833873, 0.014685498295209102], [0.021968096095962807, 0.9969333350628399, -0.07510877574825701], [-0.016378014244175104, -0.0747579608068475, -0.99706720332454]],
         t=[0.014934570176801366, -0.13235418440540456, 3.108895315846971]),
    dict(pts_q=[[-0.25309684974812285, -0.26007253397681396, -0.06670270835227243], [0.04021667472821605, 0.13333684306739718, -0.1415387432478633], [0.24454921391868917, 0.1970845216059512, -0.14936516922531012]],
         uv_p=[[543.9546390541755, 181.72598511334354], [474.4438391059402, 259.334566642049], [430.9806831384342, 268.33703324580375]],
         R=[[-0.9927685692174759, -0.10102375248106447, 0.06484419332932169], [-0.11000902273966287, 0.9818331192953972, -0.1546018782891553], [-0.04804771471933045, -0.16061733184595947, -0.9858465853371582]],
         t=[-0.2094166497480696, 0.7003753141558895, 3.1628353211659577]),
    dict(pts_q=[[-0.0773654131685951, -0.042457639987768026, -0.07243154746049908], [0.25160706977684916, -0.12648814322691157, 0.11195113814267502], [-0.14315611539796472, 0.13422522287466804, -0.14461304862397165]],
         uv_p=[[529.3069665364319, 241.64942363722], [411.865598009744, 192.97043354859724], [548.737522238237, 303.99508383309677]],
         R=[[-0.9676969604130229, -0.057822607264680234, 0.24539588198767934], [-0.10713885538734864, 0.9753992147726296, -0.19265938203790306], [-0.22821888281578565, -0.21272733230605897, -0.9500859032825729]],
         t=[-0.4616602959741692, 0.470529943397232, 1.9767441263962633]),
    dict(pts_q=[[0.22437178954583886, 0.20249141601384452, 0.05030736182414375], [0.28211110904189246, 0.23222371914898138, 0.05203720054389524], [-0.019155741223048472, -0.2012990465006173, 0.06308393769370196]],
         uv_p=[[508.0186267195266, 466.6045916336735], [489.2543482891025, 473.0748051519659], [598.3804316647822, 353.3462536480272]],
         R=[[-0.9830952432907479, -0.123283351353336, 0.13536970820015523], [-0.13725626853461467, 0.985551873566691, -0.09923820462472482], [-0.12117945109241501, -0.1161409479394538, -0.9858127716988991]],
         t=[0.08444481390410252, -0.18969308700065327, 2.38253974050789]),
    dict(pts_q=[[0.0830200320562755, -0.024270291153689838, 0.08549860834577885], [0.18243300264680823, 0.0100118346331175, 0.07888991332428263], [-0.26322150397893485, 0.17732924643127185, 0.12886027060911506]],
         uv_p=[[387.51249261565084, 367.8755780814654], [365.3606203275404, 375.2824021223259], [463.2587063466179, 413.4698079325083]],
         R=[[-0.9935035604611757, -0.02390603051569263, -0.11126175019273059], [-0.00826131801801668, 0.9902577939686785, -0.13900090686355687], [0.1135007752201367, -0.13717872717469273, -0.9840221394029502]],
         t=[0.02966817454091275, -0.026033593351901863, 3.345716960815754]),
    dict(pts_q=[[-0.19805108983203523, -0.019579027747620714, 0.0649554834776796], [0.20742174761801885, -0.201440501986628, 0.02462317499621733], [0.024383150958707578, -0.016221530564460795, 0.04401905186693658]],
         uv_p=[[522.1294092925413, 260.1764165177432], [451.9460242959665, 213.254125288934], [480.49532846311695, 253.7746672174108]],
         R=[[-0.9780955019473729, -0.1584218837304838, -0.13502479707669016], [-0.16816444319988663, 0.9836776149697328, 0.06402397871680549], [0.12267807103793404, 0.08532793541826107, -0.9887715784364298]],
         t=[0.5131274955245215, -0.16836288882779998, 3.7108093223938767]),
]


@pytest.mark.parametrize("k", range(len(HARD_P3P)))
def test_hard_p3p_instances_at_the_law_of_sines_bound(k):
    """Near-double roots: the true range sits in a cluster of the octic's roots that rounding can
    turn complex (or push past the bound); the tangent-root, bound-start and longer Newton
    polish recover it (criterion of the benchmark's failure count: 1e-6)."""
    h = {key: np.array(v) for key, v in HARD_P3P[k].items()}
    K = M.intrinsics()
    cands = M.solve(h["pts_q"], np.zeros((0, 3)), h["uv_p"], np.zeros((0, 2)), K, K)
    assert closest(cands, h["R"], h["t"]) < 1e-6


def _rig_at_bound(rng, n_q, n_p):
    """A noise-free rig whose first two q-markers make a right angle at the second, seen from
    camera p: gamma_1 equals its law-of-sines bound and gamma_2 is a double root of (3.12a)."""
    while True:
        g = M.random_rig(rng, n_q, n_p)
        X = (g.pts_q - g.t) @ g.R                       # q's markers in {p}
        d = rng.normal(size=3)
        d -= (d @ X[1]) / (X[1] @ X[1]) * X[1]
        X0 = X[1] + d * rng.uniform(0.05, 0.5) / np.linalg.norm(d)
        if X0[2] <= 0.2:
            continue
        pts_q = g.pts_q.copy()
        pts_q[0] = X0 @ g.R.T + g.t
        uv_p = M.project(g.K_p, (pts_q - g.t) @ g.R)
        if np.all((uv_p >= 0) & (uv_p <= [960, 540])):
            return g, (pts_q, g.pts_p, uv_p, g.uv_q, g.K_p, g.K_q)


@pytest.mark.parametrize("n_q,n_p", [(3, 0), (2, 1)])
def test_solutions_exactly_at_the_law_of_sines_bound(n_q, n_p):
    rng = np.random.default_rng(77 + n_q)
    for _ in range(60):
        g, args = _rig_at_bound(rng, n_q, n_p)
        assert closest(M.solve(*args), g.R, g.t) < 1e-8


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


def test_root_filter_falls_back_to_unfiltered_roots_when_robots_are_close():
    """Robots 0.3-1 m apart: eq (3.25) (observed markers farther than the observer's own) can
    reject the true root (9 of 4000 2-1 rigs); then the unfiltered roots are returned, flagged,
    and they hold the truth (issue 15, item 8)."""
    rng = np.random.default_rng(5)
    r = random_rigs(rng, 4000, 2, 1, distance=(0.3, 1.0))
    args = (r["pts_q"], r["pts_p"], r["uv_p"], r["uv_q"], r["K_p"], r["K_q"])
    strict = M.solve_batch(*args)
    assert strict.ok.all()
    fell = np.flatnonzero(strict.fallback == 1)
    assert len(fell) >= 3
    for i in fell[:3]:
        one = (r["pts_q"][i], r["pts_p"][i], r["uv_p"][i], r["uv_q"][i], r["K_p"], r["K_q"])
        cands = M.solve(*one)
        assert cands.fallback == "unfiltered" and closest(cands, r["R"][i], r["t"][i]) < 1e-8
        assert M.solve(*one, root_filter=False).fallback == ""
    assert set(np.unique(M.solve_batch(*args, root_filter=False).fallback)) == {0}
    assert M.solve(*M.random_rig(rng, 2, 1).args).fallback == ""


def test_no_valid_root_only_when_no_pose_fits_even_unfiltered():
    """Random pixels: some admit no pose with every marker in front of its camera even without
    the filter and at the loose tolerances; solve() raises NoValidRootError, the batch says count 0."""
    rng = np.random.default_rng(5)
    r = random_rigs(rng, 200, 2, 1)
    uv_p = rng.uniform([0, 0], [960, 540], size=r["uv_p"].shape)
    uv_q = rng.uniform([0, 0], [960, 540], size=r["uv_q"].shape)
    sol = M.solve_batch(r["pts_q"], r["pts_p"], uv_p, uv_q, r["K_p"], r["K_q"])
    none = np.flatnonzero(sol.count == 0)
    assert len(none) and np.all(sol.fallback[none] == 2) and np.all(sol.ambiguity[none] == 0)
    i = none[0]
    with pytest.raises(M.NoValidRootError):
        M.solve(r["pts_q"][i], r["pts_p"][i], uv_p[i], uv_q[i], r["K_p"], r["K_q"])
    assert not issubclass(M.NoValidRootError, ValueError)


def test_ambiguity_count_and_conditioning_estimate(rng):
    """Noise-free: three markers leave every candidate exact (ambiguity = number of candidates),
    a fourth marker picks one (ambiguity 1). The conditioning estimate grows as P3P markers
    approach a line, where the rotation about it is undetermined."""
    for _ in range(5):
        g = M.random_rig(rng, 3, 0)
        c = M.solve(*g.args)
        assert c.ambiguity == len(c) >= 1
        g4 = M.random_rig(rng, 2, 2)
        c4 = M.solve(*g4.args)
        assert c4.ambiguity == 1
        sol = M.solve_batch(*(a[None] for a in g4.args))
        assert sol.ambiguity[0] == 1 and sol.fallback[0] == 0
    g = M.random_rig(np.random.default_rng(1), 3, 0)
    conds = []
    for eps in (1e-1, 1e-2, 1e-3):
        pts = g.pts_q.copy()
        pts[1] = pts[0] + 0.4 * (pts[2] - pts[0]) + eps * np.array([0.3, -0.5, 0.8])
        uv = M.project(g.K_p, (pts - g.t) @ g.R)
        c = M.solve(pts, g.pts_p, uv, g.uv_q, g.K_p, g.K_q)
        assert closest(c, g.R, g.t) < 1e-6
        conds.append(c.condition)
        # the first-order bound: a pixel perturbation δ moves the pose by at most condition · ‖δ‖
        delta = rng.normal(scale=1e-4, size=uv.shape)
        moved = M.solve(pts, g.pts_p, uv + delta, g.uv_q, g.K_p, g.K_q)
        near = min(moved, key=lambda m: np.abs(m.R - c[0].R).max())
        change = max(np.radians(M.rotation_error_deg(c[0].R, near.R)),
                     np.linalg.norm(near.t - c[0].t) / np.linalg.norm(c[0].t))
        assert change <= 1.1 * c.condition * np.linalg.norm(delta)
    assert conds[0] < conds[1] < conds[2] and conds[2] > 30 * conds[0]


def test_pixels_outside_any_pinhole_image_are_rejected(rng):
    """A pixel 1e7 px from the principal point (89.996° off the axis) used to give a pose 76°
    wrong with near-zero eq (3.7) residual; it is now a clear ValueError naming the pixel."""
    g = M.random_rig(rng, 2, 1)
    uv_p = g.uv_p.copy()
    uv_p[1] = [1e7, 300.0]
    with pytest.raises(ValueError, match=r"uv_p\[1\].*off the optical axis"):
        M.solve(g.pts_q, g.pts_p, uv_p, g.uv_q, g.K_p, g.K_q)
    uv_q = g.uv_q + [0.0, -1e6]
    with pytest.raises(ValueError, match=r"uv_q\[0\].*outside any pinhole image"):
        M.solve(g.pts_q, g.pts_p, g.uv_p, uv_q, g.K_p, g.K_q)
    r = random_rigs(rng, 3, 2, 1)
    r["uv_p"][2, 0] = [5e5, 5e5]
    with pytest.raises(ValueError, match=r"uv_p\[0\].*\(problem 2\)"):
        M.solve_batch(r["pts_q"], r["pts_p"], r["uv_p"], r["uv_q"], r["K_p"], r["K_q"])
    wide = g.uv_p.copy()
    wide[0] = [480 + 700 * 11.0, 270.0]     # 84.8°: a very wide but possible pinhole view
    M.solve_batch(g.pts_q[None], g.pts_p[None], wide[None], g.uv_q[None], g.K_p, g.K_q)


def test_fast_and_checked_paths_agree(rng):
    """solve() takes a compiled-checks fast path for plain float arrays; lists, ints and a K
    scaled by its last entry go through the Python checks: same candidates."""
    g = M.random_rig(rng, 2, 1)
    a = M.solve(*g.args)
    b = M.solve(g.pts_q.tolist(), g.pts_p.tolist(), g.uv_p.tolist(), g.uv_q.tolist(), 2 * g.K_p, g.K_q)
    assert len(a) == len(b) and a.ambiguity == b.ambiguity and a.fallback == b.fallback == ""
    for x, y in zip(a, b):
        np.testing.assert_allclose(x.R, y.R, atol=1e-12)
        assert isinstance(x, M.Candidate) and x.error == pytest.approx(y.error, abs=1e-12)


@pytest.mark.parametrize("n_q,n_p", [(2, 1), (1, 2), (2, 2), (3, 0), (0, 3), (3, 1)])
def test_single_call_equals_the_batch_exactly(n_q, n_p):
    """The one-call kernel (count, fallback and ambiguity packed into its return value) gives
    bit-identical candidates, ambiguity and fallback to solve_batch (robots 0.3-1 m apart); a
    Fortran-ordered K takes the same path with the same answer."""
    rng = np.random.default_rng(11)
    r = random_rigs(rng, 30, n_q, n_p, distance=(0.3, 1.0))
    sol = M.solve_batch(r["pts_q"], r["pts_p"], r["uv_p"], r["uv_q"], r["K_p"], r["K_q"])
    for i in range(30):
        c = M.solve(r["pts_q"][i], r["pts_p"][i], r["uv_p"][i], r["uv_q"][i], r["K_p"], r["K_q"])
        assert len(c) == sol.count[i] and c.ambiguity == sol.ambiguity[i]
        assert c.fallback == M.solver.FALLBACKS[sol.fallback[i]]
        for j, x in enumerate(c):
            assert type(x) is M.Candidate and type(x.error) is float and x.R.shape == (3, 3) and x.t.shape == (3,)
            assert np.array_equal(x.R, sol.R[i, j]) and np.array_equal(x.t, sol.t[i, j]) and x.error == sol.error[i, j]
    K_f = np.asfortranarray(r["K_p"])
    d = M.solve(r["pts_q"][0], r["pts_p"][0], r["uv_p"][0], r["uv_q"][0], K_f, r["K_q"])
    assert [x.error for x in d] == list(sol.error[0, :sol.count[0]])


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
    # batched P3P: the compiled check names the collinear problem
    r = random_rigs(rng, 4, 3, 0)
    r["pts_q"][2] = line
    with pytest.raises(ValueError, match=r"problem 2\).*collinear"):
        M.solve_batch(r["pts_q"], r["pts_p"], r["uv_p"], r["uv_q"], r["K_p"], r["K_q"])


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


def test_real_roots_of_a_close_pair_and_a_cluster():
    """Roots 1e-4 apart (and three within 2e-3) are separated; their error is the conditioning's
    (ε / separation), not the iteration's."""
    for roots, tol in (([1.0, 1.0001, 2.0, 3.0], 1e-10), ([0.5, 1.0, 1.001, 1.002, 4.0], 1e-8)):
        got = M.real_roots(np.poly(roots)[::-1])
        assert len(got) == len(roots)
        np.testing.assert_allclose(got, roots, rtol=tol)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_real=st.integers(1, 7))
def test_octic_root_finder_at_the_solvers_step_tolerances(seed, n_real):
    """The solver's root finder (critical points only to OCTIC_CRIT_STEP, Taylor starts at
    critical ends) finds every root in [lo, hi] of degree-8 polynomials, each nearer its own true
    root than any other and within 1e-3 relative (it stops at OCTIC_ROOT_STEP; near other roots the
    convergence is slow, so the last step, not the order, bounds the error: up to ~1e-4 measured)."""
    from navlit.mutloc import roots as RT, solver as SV

    rng = np.random.default_rng(seed)
    roots = np.sort(rng.uniform(0.5, 4.0, n_real))
    poly = np.poly(roots) if n_real % 2 == 0 else np.polymul(np.poly(roots), [1.0, -6.0])   # 6: outside
    while len(poly) < 9:   # complex pairs fill up to degree 8
        a, b = rng.uniform(0.0, 5.0), rng.uniform(0.05, 2.0)
        poly = np.polymul(poly, [1.0, -2 * a, a * a + b * b])
    coef = poly[::-1] * rng.uniform(0.5, 3.0)
    W = np.zeros((SV.ROOT_ROWS, 10))
    W[0, :9] = coef
    k = RT._roots_table(W, 8, 0.25, 4.5, 1e-11, SV.OCTIC_ROOT_STEP, SV.OCTIC_CRIT_STEP)
    ref = M.real_roots_reference(coef, 0.25, 4.5)
    if np.min(np.diff(roots), initial=1.0) > 1e-3:
        assert k == n_real == len(ref)
        # each root nearer its own true root than any other (Newton on (3.12) then polishes it)
        err = np.abs(W[9, :k] - roots)
        gap = np.minimum(np.diff(roots, prepend=-np.inf), np.diff(roots, append=np.inf))
        assert np.all(err < gap / 2) and np.all(err < 1e-3 * roots)
    assert np.all((W[9, :k] >= 0.25) & (W[9, :k] <= 4.5)) and np.all(np.diff(W[9, :k]) >= 0)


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


def test_bench_agreement_rule_refuses_nan_or_disagreeing_peers():
    """A speed ratio is printed only for a peer whose output is finite and agrees with navlit
    (issue 15, item 1's rule): the agreement is 1 for our own candidates, 0 for NaN output,
    a wrong pose or no output."""
    from navlit.mutloc import protocols as P
    r = random_rigs(np.random.default_rng(2), 20, 3, 0)
    sol = M.solve_batch(r["pts_q"], r["pts_p"], r["uv_p"], r["uv_q"], r["K_p"], r["K_q"])
    idx = np.arange(20)
    ours = [[(sol.R[i, j], sol.t[i, j]) for j in range(sol.count[i])] for i in idx]
    assert P._agreement(ours, sol, idx) == 1.0
    nan = [[(R * np.nan, t) for R, t in c] for c in ours]
    assert P._agreement(nan, sol, idx) == 0.0
    off = [[(R, t + 10 * P.AGREE_TOL) for R, t in c] for c in ours]
    assert P._agreement(off, sol, idx) == 0.0
    assert P._agreement([[]] * 10 + ours[10:], sol, idx) == 0.5
