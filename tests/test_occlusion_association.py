"""Table 4.2's baselines at full strength and the given cars' error settings (issue 15, item 12)."""

import numpy as np
import pytest

from navlit.occlusion import association as A
from navlit.occlusion import association_ransac as AR
from navlit.occlusion import geometry as G
from navlit.occlusion import protocols as P

K = G.KITTI_K


def _rigid(yaw, t):
    return G.yaw_matrix(yaw), np.asarray(t, float)


def _tracks(bodies, W=5):
    """Project points of rigid bodies over W frames: each body is (points (n, 3), R, t) applied per frame."""
    uv, lab = [], []
    for k, (X, R, t) in enumerate(bodies):
        Xs = [X]
        for _ in range(W - 1):
            Xs.append(Xs[-1] @ R.T + t)
        uv.append(np.stack([G.project(K, x) for x in Xs], axis=1))
        lab.append(np.full(len(X), k))
    return np.concatenate(uv), np.concatenate(lab)


def _plane(rng, n, centre, normal_yaw, size=(1.6, 1.2)):
    """n points on a vertical rectangle (a car's face) centred at ``centre``, turned by ``normal_yaw``."""
    local = np.c_[rng.uniform(-size[0] / 2, size[0] / 2, n), rng.uniform(-size[1] / 2, size[1] / 2, n), np.zeros(n)]
    return local @ G.yaw_matrix(normal_yaw).T + centre


def test_homography_chains_recover_planar_rigid_motions_exactly(rng):
    # three car faces in different parts of the image, each with its own rigid motion, noise-free; no
    # face covers the focus of expansion of forward motion, where two motions agree within the threshold
    bodies = [(_plane(rng, 150, [-4.0, 0.5, 14.0], 0.3), *_rigid(0.0, [0, 0, -0.8])),
              (_plane(rng, 120, [0.0, 2.0, 12.0], 0.0), *_rigid(0.0, [0, 0, 0.3])),
              (_plane(rng, 100, [4.0, 0.5, 16.0], -0.2), *_rigid(0.0, [0.9, 0, -0.2]))]
    uv, lab = _tracks(bodies)
    valid = np.ones(uv.shape[:2], bool)
    pred = AR.multiframe_ransac_baseline(uv, valid, K, 3, lab, seed=3)
    np.testing.assert_array_equal(pred, lab)  # segmentation error 0


def test_fundamental_chain_of_a_rigid_body_explains_its_tracks_exactly(rng):
    # a non-planar body: the F chain fitted to its tracks has zero residual on them, the other body's do not
    X0 = np.c_[rng.uniform(-8, -1, 200), rng.uniform(-2, 1.5, 200), rng.uniform(10, 30, 200)]
    X1 = np.c_[rng.uniform(1, 6, 150), rng.uniform(-1, 1.5, 150), rng.uniform(10, 18, 150)]
    uv, lab = _tracks([(X0, *_rigid(0.0, [0, 0, -1.0])), (X1, *_rigid(0.04, [1.2, 0, 0.2]))])
    Xn = (np.c_[uv.reshape(-1, 2), np.ones(uv.shape[0] * uv.shape[1])] @ np.linalg.inv(K).T)[:, :2].reshape(uv.shape)
    V = np.ones(uv.shape[:2], bool)
    on = lab == 0
    chain = np.stack([AR.fundamentals_8pt(Xn[on, p][None], Xn[on, p + 1][None]) for p in range(4)], axis=1)
    r = AR.chain_residuals("F", chain, Xn, V, K[0, 0])[0]
    assert r[on].max() < 1e-12
    assert np.median(r[~on]) > 1.0


def test_multiframe_ransac_is_deterministic_and_handles_missing_frames(rng):
    bodies = [(_plane(rng, 80, [-3.0, 0.5, 12.0], 0.2), *_rigid(0.0, [0, 0, -0.5])),
              (_plane(rng, 80, [3.0, 0.5, 12.0], 0.0), *_rigid(0.0, [0.4, 0, 0.2]))]
    uv, lab = _tracks(bodies)
    uv = uv + rng.normal(0, 0.3, uv.shape)
    valid = np.ones(uv.shape[:2], bool)
    valid[::7, 0] = False  # some tracks start late
    a = AR.multiframe_ransac(uv, valid, K, 2, seed=5)
    np.testing.assert_array_equal(a, AR.multiframe_ransac(uv, valid, K, 2, seed=5))
    assert (A.match_clusters(a, lab) == lab).mean() > 0.9  # noisy: points where the motions agree are ambiguous


def test_chain_residual_kernel_matches_numpy_reference(rng):
    chain = rng.normal(size=(6, 3, 3, 3))
    X = rng.normal(size=(40, 4, 2))
    V = rng.random((40, 4)) < 0.7
    for kind in "HF":
        np.testing.assert_allclose(AR.chain_residuals(kind, chain, X, V, 700.0),
                                   AR.chain_residuals_ref(kind, chain, X, V, 700.0), rtol=1e-9)


def test_minimal_solvers_are_exact(rng):
    H = rng.normal(size=(3, 3))
    a = rng.uniform(-0.5, 0.5, (4, 6, 2))
    x = np.c_[a.reshape(-1, 2), np.ones(24)] @ H.T
    b = (x[:, :2] / x[:, 2:]).reshape(4, 6, 2)
    Hs = AR.homographies_dlt(a, b)
    np.testing.assert_allclose(Hs / Hs[:, 2:, 2:], np.broadcast_to(H / H[2, 2], (4, 3, 3)), atol=1e-8)
    X = np.c_[rng.uniform(-3, 3, (10, 2)), rng.uniform(5, 20, 10)]
    R, t = G.yaw_matrix(0.1), np.array([0.5, 0.1, -1.0])
    a1, b1 = X[:, :2] / X[:, 2:], (X @ R.T + t)[:, :2] / (X @ R.T + t)[:, 2:]
    F = AR.fundamentals_8pt(a1[None], b1[None])
    assert AR.sampson_errors(F, a1, b1).max() < 1e-16
    assert abs(np.linalg.det(F[0])) < 1e-12


@pytest.mark.parametrize("kwargs, match", [
    ({"tracks_uv": np.zeros((5, 3))}, "tracks_uv"),
    ({"K": np.zeros((3, 3))}, "K must"),
    ({"n_models": 0}, "n_models"),
    ({"models": "X"}, "models"),
    ({"thresh_px": -1.0}, "thresh_px"),
    ({"neighbours": 3}, "neighbours"),
])
def test_multiframe_ransac_bad_inputs(kwargs, match):
    args = {"tracks_uv": np.zeros((5, 3, 2)), "valid": np.ones((5, 3), bool), "K": K, "n_models": 2}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        AR.multiframe_ransac(**args)


def test_baseline_rejects_labels_of_the_wrong_length():
    with pytest.raises(ValueError, match="labels_true"):
        AR.multiframe_ransac_baseline(np.zeros((5, 3, 2)), np.ones((5, 3), bool), K, 2, np.zeros(4))
    with pytest.raises(ValueError, match="kind"):
        AR.chain_residuals("E", np.zeros((1, 2, 3, 3)), np.zeros((3, 3, 2)), np.ones((3, 3), bool))


def test_spectral_clustering_lanczos_path_finds_blocks(rng):
    lab = np.repeat(np.arange(3), 200)  # 600 points: the Lanczos branch
    W = np.where(lab[:, None] == lab[None], 0.9, 0.01) + rng.uniform(0, 0.01, (600, 600))
    W = (W + W.T) / 2
    pred = A.match_clusters(A.spectral_clustering(W, 3), lab)
    np.testing.assert_array_equal(pred, lab)


# ----------------------------------------------------------------------------- given cars
def test_detector_setting_has_the_thesis_detector_error():
    seeds = range(100, 103)  # validation sequences
    small = P.given_errors(seeds, "navlit")
    big = P.given_errors(seeds, "detector")
    assert small["n"] == big["n"] > 20
    assert small["t"] < 1.0 and small["dim"] < 0.3
    # Table 4.3, "Initialization by [129]": 5.61 m translation, 3.23 m dimensions per car
    assert big["t"] == pytest.approx(P.THESIS_GIVEN_ERROR["t"], rel=0.15)
    assert big["dim"] == pytest.approx(P.THESIS_GIVEN_ERROR["dim"], rel=0.15)
    # depth and lateral errors are the navlit ones scaled by the same factor
    nav, det = P.GIVEN_NOISE["navlit"], P.GIVEN_NOISE["detector"]
    assert det["depth_rel"] / nav["depth_rel"] == pytest.approx(det["lateral"] / nav["lateral"])


def test_given_setting_bad_name():
    with pytest.raises(ValueError, match="given must be one of"):
        P.given_errors([100], "kitti")


def test_methods_do_not_change_the_random_stream():
    a = P.association_sequence(4002, n_frames=3, pair_step=1, methods=("Ours",))
    b = P.association_sequence(4002, n_frames=3, pair_step=1, methods=("Ours", "BBox", "RAS"))
    assert a["errors"]["Ours"] == b["errors"]["Ours"]
    c = P.association_sequence(4002, n_frames=3, pair_step=1, methods=("BBox",), given="detector")
    assert c["errors"]["BBox"]["All"]["n"] >= 0
