"""Chapter 4 synthetic road scenes and association: ground truth, kernels vs references, baselines."""

import numpy as np
import pytest

from navlit.occlusion import association as A, geometry as G, model as M, scenes as S


@pytest.fixture(scope="module")
def scene():
    sc = S.make_road_scene(4003, n_frames=4)
    renders = [S.render(sc, t) for t in range(sc.n_frames)]
    return sc, renders, S.simulate_tracks(sc, n_points=600, renders=renders)


def test_zbuffer_agrees_with_ray_casting(scene):
    sc, renders, _ = scene
    depth, ids, owner = renders[1]
    c, d, w, _ = S._all_boxes(sc, 1)
    pix = G.pixel_grid(sc.size)
    z, idx = G.raycast_boxes(sc.K, pix, c, d, w)
    z, idx = z.reshape(depth.shape), idx.reshape(depth.shape)
    assert (idx == ids).mean() > 0.999  # only pixels exactly on an edge may differ
    same = (idx == ids) & np.isfinite(z)
    np.testing.assert_allclose(depth[same], z[same], rtol=1e-9)
    assert (ids == -1).any() and (S.car_labels(ids, owner) >= 0).any()


def test_scene_is_deterministic_and_cars_rest_on_the_road():
    a, b = S.make_road_scene(11), S.make_road_scene(11)
    np.testing.assert_array_equal(a.car_pos, b.car_pos)
    np.testing.assert_allclose(a.car_pos[..., 1] + a.car_dims[:, 2] / 2, G.CAMERA_HEIGHT)
    assert a.n_cars >= 1 and not np.array_equal(a.car_pos[0], S.make_road_scene(12).car_pos[0])
    moving = a.car_dynamic
    assert np.all(np.linalg.norm(a.car_pos[-1] - a.car_pos[0], axis=1)[~moving] == 0)
    with pytest.raises(ValueError, match="n_frames"):
        S.make_road_scene(0, n_frames=1)


def test_tracks_ground_truth_is_consistent(scene):
    sc, renders, tr = scene
    for t in range(sc.n_frames):
        rows = tr.frame == t
        _, ids, owner = renders[t]
        u, v = np.rint(tr.true_pixel[rows]).T.astype(int)
        assert (S.car_labels(ids, owner)[v, u] == tr.label[rows]).mean() > 0.99
        assert np.all(tr.depth[rows] > 0)
    inl = ~tr.outlier
    assert np.std(tr.pixel[inl] - tr.true_pixel[inl]) == pytest.approx(0.7, rel=0.15)
    pair = S.frame_pair(sc, tr, 2)
    assert len(pair.label) > 100 and len(np.unique(pair.track)) == len(pair.track)
    assert not pair.dynamic[pair.label < 0].any()


def test_detections_cover_visible_cars(scene):
    sc, renders, _ = scene
    lab = S.car_labels(*renders[0][1:])
    det = S.detect(sc, 0, lab)
    assert len(det.car) >= 1 and np.all(det.box[:, 2] > det.box[:, 0]) and np.all(det.box[:, 3] > det.box[:, 1])
    for i, b in zip(det.car, det.box):
        vv, uu = np.nonzero(lab == i)
        true = np.array([uu.min(), vv.min(), uu.max(), vv.max()])
        size = true[2] - true[0]
        assert np.abs(b - true).max() < 0.5 * size + 10
    assert all(len(c) == len(s) for c, s in zip(det.candidates, det.scores))


def _pair_inputs(scene, t=2):
    sc, renders, tr = scene
    pair = S.frame_pair(sc, tr, t)
    det = S.detect(sc, t - 1, S.car_labels(*renders[t - 1][1:]))
    go = S.given_objects(sc, t, det.car, np.random.default_rng(0))
    R, tv = go.motions()
    return sc, pair, det, go, R, tv


@pytest.mark.parametrize("mode", ["approx", "exact", "none"])
def test_association_kernel_matches_numpy_reference(scene, mode):
    sc, pair, det, go, R, tv = _pair_inputs(scene)
    sel = slice(0, 120)
    s = A.association_scores(pair.prev[sel], pair.cur[sel], sc.K, go.pos_prev, go.covs, R, tv, transmission=mode)
    ref = A.association_scores_ref(pair.prev[sel], pair.cur[sel], sc.K, go.pos_prev, go.covs, R, tv,
                                   transmission=mode)
    np.testing.assert_allclose(s, ref, rtol=1e-9, atol=1e-12)
    assert s.max() > 0.1


def test_association_probabilities_are_normalised_and_mostly_right(scene):
    sc, pair, det, go, R, tv = _pair_inputs(scene)
    s = A.association_scores(pair.prev, pair.cur, sc.K, go.pos_prev, go.covs, R, tv)
    P = A.association_probabilities(s)
    np.testing.assert_allclose(P.sum(axis=1), 1.0)
    assert P.shape == (len(pair.prev), len(det.car) + 1) and np.all(P >= 0)
    lab = A.assign(P)
    pred = np.where(lab >= 0, det.car[np.maximum(lab, 0)], -1)
    y = np.where(np.isin(pair.label, det.car), pair.label, -1)
    err = A.association_errors(y, pred, probs=None)
    assert err["n"] > 50 and err["hard"] < 0.3
    with pytest.raises(ValueError, match="non-negative"):
        A.association_probabilities(-s)


def test_reprojection_error_is_zero_at_the_true_depth(scene):
    sc, renders, tr = scene
    t = 2
    a = np.flatnonzero(tr.frame == t - 1)
    b = np.flatnonzero(tr.frame == t)
    _, ia, ib = np.intersect1d(tr.track[a], tr.track[b], return_indices=True)
    a, b = a[ia], b[ib]
    cars = np.unique(tr.label[a][tr.label[a] >= 0])
    go = S.given_objects(sc, t, cars, np.random.default_rng(0), depth_rel=0, lateral=0, dims_sd=0, yaw_sd=0,
                         vel_sd=0)
    R, tv = go.motions()
    on = np.isin(tr.label[a], cars)
    k = np.searchsorted(cars, tr.label[a][on])
    lam = np.zeros((on.sum(), len(cars), 1))
    lam[np.arange(on.sum()), k, 0] = tr.depth[a][on]
    lam[lam == 0] = 10.0
    E = A.reprojection_error(tr.true_pixel[a][on], tr.true_pixel[b][on], lam, sc.K, R, tv)
    assert np.abs(E[np.arange(on.sum()), k, 0]).max() < 1e-6


def test_bbox_baseline_picks_the_nearest_enclosing_box():
    boxes = np.array([[0, 0, 10, 10], [5, 5, 20, 20]], float)
    pix = np.array([[2, 2], [7, 7], [15, 15], [30, 30]], float)
    np.testing.assert_array_equal(A.bbox_baseline(pix, boxes, [20.0, 10.0]), [0, 1, 1, -1])
    np.testing.assert_array_equal(A.bbox_baseline(pix, boxes, [5.0, 10.0]), [0, 0, 1, -1])


def test_ransac_separates_two_rigid_motions(rng):
    K = G.KITTI_K
    X = np.c_[rng.uniform(-10, 10, 400), rng.uniform(-2, 1.5, 400), rng.uniform(8, 40, 400)]
    lab = (np.arange(400) >= 250).astype(int)
    Rz = G.yaw_matrix(0.03)
    X1 = np.where(lab[:, None] == 0, X - [0, 0, 1.0], X @ Rz.T + [1.5, 0, 0.3])
    pred = A.ransac_baseline(G.project(K, X), G.project(K, X1), 2, lab, seed=1)
    assert (pred == lab).mean() > 0.95


def test_spectral_clustering_finds_two_motions(rng):
    T = 5
    base = rng.uniform(0, 500, (200, 1, 2))
    vel = np.where(np.arange(200)[:, None, None] < 120, [[[4.0, 0.0]]], [[[-3.0, 2.0]]])
    uv = base + vel * np.arange(T)[None, :, None] + rng.normal(0, 0.3, (200, T, 2))
    lab = (np.arange(200) >= 120).astype(int)
    pred = A.motion_segmentation_baseline(uv, np.ones((200, T), bool), 2, lab)
    assert (pred == lab).mean() > 0.95


def test_cuboid_oracle_matches_ground_truth(scene):
    sc, renders, tr = scene
    rows = tr.frame == 1
    cp, cy = S.cars_in_camera(sc, 1)
    off, pd = S.car_parts(sc.car_dims)
    R = G.yaw_matrix(cy)
    parts = (cp[:, None] + np.einsum("nij,nkj->nki", R, off)).reshape(-1, 3)
    # with every box of the scene the z-buffer is the ground truth itself
    c, d, w, owner = S._all_boxes(sc, 1)
    lab = A.cuboid_baseline(tr.true_pixel[rows], sc.K, c, d, w)
    assert (owner[lab] == tr.label[rows]).mean() > 0.99
    assert parts.shape == (2 * sc.n_cars, 3)


def test_bad_input_raises(scene):
    sc, pair, det, go, R, tv = _pair_inputs(scene)
    with pytest.raises(ValueError, match="pix_cur"):
        A.association_scores(pair.prev, pair.cur[:-1], sc.K, go.pos_prev, go.covs, R, tv)
    with pytest.raises(ValueError, match="empty"):
        A.association_scores(pair.prev, pair.cur, sc.K, np.zeros((0, 3)), np.zeros((0, 3, 3)), R[:0], tv[:0])
    with pytest.raises(ValueError, match="positive definite"):
        A.association_scores(pair.prev, pair.cur, sc.K, go.pos_prev, -go.covs, R, tv)
    with pytest.raises(ValueError, match="sigma_px"):
        A.association_scores(pair.prev, pair.cur, sc.K, go.pos_prev, go.covs, R, tv, sigma_px=0)
    with pytest.raises(ValueError, match="orthonormal"):
        A.association_scores(pair.prev, pair.cur, sc.K, go.pos_prev, go.covs, 2 * R, tv)


def test_meshcat_scene_of_translucent_ellipsoids(scene):
    import umsgpack

    from navlit.occlusion import plots

    sc, renders, tr = scene
    cp, cy = S.cars_in_camera(sc, 1)
    front = G.box_corners(cp, sc.car_dims, cy)[..., 2].min(1) > 1.0
    pts = np.c_[np.zeros(5), np.ones(5), np.linspace(5, 20, 5)]
    view = plots.road_scene_3d(cp[front], sc.car_dims[front], cy[front], points=pts, n_rays=3)
    cmds = [umsgpack.unpackb(c) for c in view.commands()]
    objs = [c for c in cmds if c["type"] == "set_object"]
    ells = [c for c in objs if "ellipsoid" in c["path"]]
    assert len(ells) == front.sum()
    mat = ells[0]["object"]["materials"][0]
    assert mat["transparent"] and mat["opacity"] < 1
    assert any("frustum" in c["path"] for c in objs) and any("rays" in c["path"] for c in objs)
    assert "<iframe" in view.iframe()
