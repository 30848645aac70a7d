"""Parsers on the copies in ../shared/data, and the errors a user needs."""

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from navlit import datasets


def test_registry_covers_every_shared_file(data_dir):
    on_disk = {str(p.relative_to(data_dir)) for p in data_dir.rglob("*") if p.is_file() and p.name != "README.md"}
    assert on_disk == set(datasets.REGISTRY)


def test_registry_hashes_match_readme_and_files(data_dir):
    readme = (data_dir / "README.md").read_text()
    for key, digest in datasets.REGISTRY.items():
        assert datasets._sha256(data_dir / key) == digest, key
        if not key.startswith("dmlab_mazes"):  # the README lists stage/carmen hashes explicitly
            assert digest in readme, key
    for key, url in datasets.URLS.items():
        assert url.startswith("https://raw.githubusercontent.com/") and re.search(r"/[0-9a-f]{40}/", url), key


@pytest.mark.parametrize("name,size,native", [("cave", (16.0, 16.0), (500, 500)),
                                              ("hospital_section", (45.25, 18.45), (443, 1086))])
def test_stage_world_sizes(data_dir, name, size, native):
    g = datasets.stage_world(name)
    assert g.occupied.dtype == bool and g.shape == native
    assert g.size_m[0] == pytest.approx(size[0]) and g.size_m[1] == pytest.approx(size[1], abs=0.05)
    assert g.origin == (-size[0] / 2, -size[1] / 2)
    assert 0.01 < g.occupied.mean() < 0.5
    c = datasets.stage_world(name, resolution=0.18)
    assert c.resolution == 0.18
    assert c.shape == (int(np.ceil(size[1] / 0.18 - 1e-9)), int(np.ceil(size[0] / 0.18)))
    # resampling keeps every obstacle: each occupied native pixel lies in an occupied coarse cell
    ii, jj = np.nonzero(g.occupied)
    sx, sy = size[0] / native[1], size[1] / native[0]  # metres per pixel along x and y
    xy = np.stack([g.origin[0] + (jj + 0.5) * sx, g.origin[1] + (ii + 0.5) * sy], -1)
    ci = c.world_to_cell(xy)
    assert c.occupied[ci[:, 0], ci[:, 1]].all()
    # the image's top row is the grid's last row (y up)
    import cv2

    img = cv2.imread(str(data_dir / datasets.STAGE_WORLDS[name][0]), cv2.IMREAD_GRAYSCALE)
    assert (g.occupied == (img[::-1] < 128)).all()


def test_stage_world_bad_input():
    with pytest.raises(ValueError, match="unknown Stage world"):
        datasets.stage_world("cavern")
    with pytest.raises(ValueError, match="resolution"):
        datasets.stage_world("cave", resolution=-1)


@pytest.mark.parametrize("name,scans,beams", [("intel", 910, 180), ("freiburg-079", 4791, 360)])
def test_carmen_log(data_dir, name, scans, beams):
    log = datasets.carmen_log(name)
    assert log.poses.shape == (scans, 3) and log.ranges.shape == (scans, beams)
    assert log.angles.shape == (beams,) and log.angles[0] == pytest.approx(-np.pi / 2)
    assert np.all(np.diff(log.angles) > 0) and log.angles[-1] < np.pi / 2
    assert np.isfinite(log.poses).all() and (log.ranges >= 0).all()
    assert np.mean(np.diff(log.timestamps) >= 0) > 0.99  # intel has 4 small steps back in time
    no_return = log.ranges >= log.max_range
    assert 0 < no_return.mean() < 0.05  # the SICK's ~81.9 m "no return" readings
    assert np.abs(log.poses[:, 2]).max() <= np.pi + 1e-6


def test_carmen_first_scan_values(data_dir):
    log = datasets.carmen_log("intel")
    assert log.ranges[0, :3].tolist() == [1.09, 1.08, 1.08]


def test_dmlab_maze(data_dir):
    m = datasets.dmlab_maze("09x09/planning/0001")
    assert m.shape == (9, 9)
    assert m.walls[0].all() and m.walls[-1].all() and m.walls[:, 0].all()
    assert m.goals.tolist() == [[1, 1]] and m.spawns.tolist() == [[7, 4]]
    assert m.variations.shape == (9, 9)
    # the same file through a plain path
    m2 = datasets.dmlab_maze(data_dir / "dmlab_mazes/09x09/planning/0001.entityLayer")
    assert (m2.walls == m.walls).all()
    for k in range(1, 11):
        maze = datasets.dmlab_maze(f"09x09/planning/{k:04d}")
        assert len(maze.goals) >= 1 and len(maze.spawns) >= 1 and not maze.walls[tuple(maze.goals[0])]


def test_dmlab_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="entityLayer"):
        datasets.dmlab_maze(tmp_path / "nope.entityLayer")


def test_unknown_name():
    with pytest.raises(KeyError, match="not a navlit data file"):
        datasets.fetch("stage/moon.png")
    with pytest.raises(ValueError, match="unknown CARMEN log"):
        datasets.carmen_log("mit")


def test_hash_mismatch_says_what_to_do(data_dir, tmp_path, monkeypatch):
    bad = tmp_path / "stage" / "cave.png"
    bad.parent.mkdir()
    bad.write_bytes((data_dir / "stage/cave.png").read_bytes()[:-10])
    monkeypatch.setenv("NAVLIT_DATA_DIR", str(tmp_path))
    with pytest.raises(datasets.DatasetError, match="delete it"):
        datasets.stage_world("cave")


def test_missing_file_without_network_says_what_to_do(tmp_path, monkeypatch):
    import pooch

    def no_network(*args, **kwargs):
        raise ConnectionError("no network in tests")

    monkeypatch.setattr(pooch, "retrieve", no_network)
    monkeypatch.setenv("NAVLIT_DATA_DIR", str(tmp_path))
    with pytest.raises(datasets.DatasetError, match="NAVLIT_DATA_DIR"):
        datasets.carmen_log("intel")


def test_cached_copy_is_used_read_only(data_dir, tmp_path, monkeypatch):
    import pooch

    monkeypatch.setattr(pooch, "retrieve", lambda *a, **k: pytest.fail("must not download"))
    shutil.copytree(data_dir / "stage", tmp_path / "stage")
    monkeypatch.setenv("NAVLIT_DATA_DIR", str(tmp_path))
    assert datasets.fetch("stage/cave.png") == Path(tmp_path / "stage/cave.png").resolve()
