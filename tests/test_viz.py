"""Static meshcat scenes: the HTML holds meshcat's viewer and exactly the recorded scene."""

import base64
import re

import matplotlib
import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np
import pytest
import umsgpack

from navlit import viz


def decode(html):
    blobs = re.findall(r'_b64\("([A-Za-z0-9+/=]+)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_scene_html_contains_viewer_and_objects():
    scene = viz.StaticScene(height=300)
    scene["world/box"].set_object(g.Box([1, 2, 3]), g.MeshLambertMaterial(color=0xFF0000))
    scene["world/box"].set_transform(tf.translation_matrix([1, 2, 3]))
    scene["world/ball"].set_object(g.Sphere(0.5))
    scene.set_camera([4, -4, 3])
    html = scene.html()
    assert "MeshCat.Viewer" in html and "handle_command_bytearray" in html
    assert len(html) > 500_000  # meshcat's viewer bundle is inlined, no server, no CDN
    assert "ws://" not in html.split("<script>")[0]
    cmds = decode(html)
    kinds = [c["type"] for c in cmds]
    assert kinds.count("set_object") == 2 and "set_transform" in kinds and "set_property" in kinds
    box = next(c for c in cmds if c["type"] == "set_object" and c["path"] == "/meshcat/world/box")
    geom = box["object"]["geometries"][0]
    assert geom["type"] == "BoxGeometry" and (geom["width"], geom["height"], geom["depth"]) == (1, 2, 3)
    tr = next(c for c in cmds if c["type"] == "set_transform")
    assert np.allclose(np.array(tr["matrix"]).reshape(4, 4).T[:3, 3], [1, 2, 3])


def test_scene_tree_semantics_and_iframe():
    scene = viz.StaticScene()
    scene["a/b"].set_object(g.Sphere(1))
    scene["a/c"].set_object(g.Sphere(2))
    scene["a/b"].delete()
    paths = [c["path"] for c in decode(scene.html()) if c["type"] == "set_object"]
    assert paths == ["/meshcat/a/c"]
    frame = scene._repr_html_()
    assert frame.startswith('<div class="navlit-meshcat"') and "srcdoc=" in frame
    assert '"' not in frame.split('srcdoc="', 1)[1].split('" style=')[0]  # quotes escaped


def test_occupancy_mesh():
    occ = np.zeros((3, 4), bool)
    occ[1, 2] = occ[0, 0] = True
    v, f = viz.occupancy_mesh(occ, 0.5, 2.0, origin=(-1, -1))
    assert v.shape == (16, 3) and f.shape == (24, 3) and f.max() == 15
    assert v[:, 2].min() == 0 and v[:, 2].max() == 2
    assert v[:, 0].min() == -1 and v[:, 0].max() == pytest.approx(0.5)
    with pytest.raises(ValueError, match="2D"):
        viz.occupancy_mesh(np.zeros(3, bool), 1, 1)


def test_bad_scene_arguments():
    with pytest.raises(ValueError, match="height"):
        viz.StaticScene(height=0)
    with pytest.raises(ValueError, match="position"):
        viz.StaticScene().set_camera([1, 2])


def test_style_applies():
    viz.use_style()
    assert matplotlib.rcParams["axes.prop_cycle"].by_key()["color"][0] == viz.COLORS["blue"]
    assert matplotlib.rcParams["image.origin"] == "lower"
