"""A meshcat scene of a mutual-localization problem: both cameras with their frusta, the markers,
the observation rays, and reconstructed scene points (``navlit.viz.StaticScene``, offline HTML).

Everything is drawn in camera p's frame {p}; meshcat is z-up, so {p} (x right, y down, z
forward) is shown with forward = meshcat x, left = meshcat y, up = meshcat z.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TO_MESHCAT", "frustum_segments", "mutloc_scene", "frame_scene"]

#: {p} coordinates → meshcat's z-up world
TO_MESHCAT = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def frustum_segments(K, size, R_wc, c, depth: float = 0.25) -> np.ndarray:
    """Line segments (2·8, 3) of a camera's viewing pyramid of the given ``depth`` (metres):
    four edges from the centre and the image rectangle, in the parent frame."""
    w, h = size
    corners = np.array([[0, 0, 1], [w, 0, 1], [w, h, 1], [0, h, 1]], float) @ np.linalg.inv(K).T
    corners = corners / corners[:, 2:] * depth
    P = corners @ np.asarray(R_wc).T + c
    segs = []
    for i in range(4):
        segs += [c, P[i], P[i], P[(i + 1) % 4]]
    return np.array(segs)


def _lines(scene, path, segments, color, width=2):
    import meshcat.geometry as g

    pts = (np.asarray(segments) @ TO_MESHCAT.T).T.astype(np.float32)
    scene[path].set_object(g.LineSegments(g.PointsGeometry(pts), g.LineBasicMaterial(color=color, linewidth=width)))


def mutloc_scene(pts_q, pts_p, R, t, K_p, K_q, *, size=(960, 540), R_true=None, t_true=None, points=None,
                 point_colors=None, height: int = 480, title: str = "mutual localization") :
    """Both cameras (p at the origin, q at −Rᵀt), frusta, the markers (q's at Rᵀ(qᵢ − t), p's at
    pᵢ), rays from each camera to the markers it sees, optional ground-truth camera q (grey) and
    reconstructed ``points`` (n, 3) in {p}. Returns a :class:`navlit.viz.StaticScene`."""
    import meshcat.geometry as g
    import meshcat.transformations as tf

    from ..viz import StaticScene

    R, t = np.asarray(R, float), np.asarray(t, float)
    scene = StaticScene(height=height, title=title)
    c_q = -R.T @ t
    Rq_wc = R.T                                   # q's axes in {p}
    _lines(scene, "mutloc/cameras/p", frustum_segments(K_p, size, np.eye(3), np.zeros(3)), 0x0072B2, 3)
    _lines(scene, "mutloc/cameras/q", frustum_segments(K_q, size, Rq_wc, c_q), 0xE69F00, 3)
    if R_true is not None:
        Rt, tt = np.asarray(R_true, float), np.asarray(t_true, float)
        _lines(scene, "mutloc/cameras/q_true", frustum_segments(K_q, size, Rt.T, -Rt.T @ tt), 0x999999, 1)
    mq = (np.asarray(pts_q, float) - t) @ R       # q's markers in {p}
    mp = np.asarray(pts_p, float)
    palette = [0xD55E00, 0x009E73, 0x0072B2, 0xF0E442, 0xCC79A7]
    for name, M, cam in (("q", mq, np.zeros(3)), ("p", mp, c_q)):
        for i, X in enumerate(M):
            scene[f"mutloc/markers/{name}{i}"].set_object(g.Sphere(0.03), g.MeshLambertMaterial(color=palette[i % 5]))
            scene[f"mutloc/markers/{name}{i}"].set_transform(tf.translation_matrix(TO_MESHCAT @ X))
        if len(M):   # the observation rays: camera p sees q's markers, camera q sees p's
            segs = np.array([v for X in M for v in (cam, X)])
            _lines(scene, f"mutloc/rays/seen_by_{'p' if name == 'q' else 'q'}", segs, 0x56B4E9 if name == "q" else 0xCC79A7, 1)
    if points is not None and len(points):
        P = (np.asarray(points, float) @ TO_MESHCAT.T).T.astype(np.float32)
        if point_colors is None:
            col = np.tile(np.array([[0.2], [0.2], [0.2]], np.float32), (1, P.shape[1]))
        else:
            col = (np.asarray(point_colors, np.float32).T / 255.0)
        scene["mutloc/points"].set_object(g.PointsGeometry(P, color=col), g.PointsMaterial(size=0.03))
    centre = TO_MESHCAT @ (0.5 * c_q)
    scene["mutloc"].set_transform(tf.translation_matrix(-centre))
    scene.set_camera([-1.2, -1.6, 1.2])
    return scene


def frame_scene(frame, robot_p, robot_q, method: str = "mutual_refined", height: int = 460):
    """The scene of a rendered :class:`navlit.mutloc.sim.Frame`: ``method``'s pose (2-2 markers),
    the true pose of q, and the oracle correspondences triangulated with the estimated pose."""
    from . import sim

    est, oracle, _ = sim.estimate_all(frame, robot_p, robot_q)
    R, t = est[method]
    pts = sim.triangulate(*oracle, frame.cam_p.K, frame.cam_q.K, R, t)
    iq, ip = list(robot_q.pair), list(robot_p.pair)
    return mutloc_scene(robot_q.markers[iq], robot_p.markers[ip], R, t, frame.cam_p.K, frame.cam_q.K,
                        R_true=frame.R, t_true=frame.t, points=pts[pts[:, 2] > 0], height=height)
