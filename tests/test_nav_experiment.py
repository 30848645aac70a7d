"""``python -m navlit.experiments nav``: the evaluation command on any maze folder, a tiny
train + collect in quick mode, and the run specs of §5.4.1 (navlit/nav/protocols.py)."""

import json
import shutil
from pathlib import Path

import pytest

from navlit.experiments.__main__ import main
from navlit.nav import mazes, protocols
from navlit.results import SIDECAR_SUFFIX, REQUIRED_PROVENANCE

KEYS = {"reward", "goal_hits", "latency_1_gt_1", "distance_inefficiency"}


@pytest.fixture(scope="module")
def maze_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("mazes")
    for i in range(2):
        mazes.save_entity_layer(mazes.generate_maze(5, seed=i, name=f"m{i}"), d / f"m{i}")
    return d


def _evaluate_json(capsys, *args):
    assert main(["nav", "--evaluate", *args, "--episodes", "1", "--episode-steps", "40", "--seed", "3",
                 "--json"]) == 0
    out = capsys.readouterr().out
    return json.loads(out)  # exactly one JSON object (json.loads rejects trailing text)


@pytest.mark.parametrize("agent", ["random", "wall-follower", "oracle"])
def test_evaluate_prints_one_json_object_for_a_maze_folder(capsys, maze_dir, agent):
    res = _evaluate_json(capsys, "--agent", agent, "--maps", str(maze_dir))
    assert set(res["mean"]) == KEYS and set(res["std"]) == KEYS
    assert [m["map"] for m in res["maps"]] == ["m0", "m1"]
    assert res["episodes"] == 2 and all(m["episodes"] == 1 for m in res["maps"])
    assert res["config"]["episode_steps"] == 40


@pytest.mark.parametrize("agent", ["hybrid", "hybrid:oracle"])
def test_evaluate_accepts_the_chapter_7_hybrid_agent(capsys, maze_dir, agent):
    res = _evaluate_json(capsys, "--agent", agent, "--maps", str(maze_dir))
    assert set(res["mean"]) == KEYS and [m["map"] for m in res["maps"]] == ["m0", "m1"]


def test_evaluate_with_a_bad_hybrid_map_names_the_choices(maze_dir):
    with pytest.raises(SystemExit, match="after 'hybrid:' give a map"):
        main(["nav", "--evaluate", "--agent", "hybrid:nope", "--maps", str(maze_dir), "--json"])


def test_evaluate_accepts_a_glob_and_is_deterministic(capsys, maze_dir):
    a = _evaluate_json(capsys, "--agent", "random", "--maps", str(maze_dir / "m1*.entityLayer"))
    b = _evaluate_json(capsys, "--agent", "random", "--maps", str(maze_dir / "m1*.entityLayer"))
    assert [m["map"] for m in a["maps"]] == ["m1"]
    assert a == b


def test_evaluate_on_an_empty_folder_says_what_is_missing(tmp_path):
    with pytest.raises(SystemExit, match=r"no \.entityLayer files"):
        main(["nav", "--evaluate", "--agent", "random", "--maps", str(tmp_path), "--json"])


def test_evaluate_with_an_unknown_agent_names_the_choices(maze_dir, tmp_path):
    with pytest.raises(SystemExit, match="neither a scripted agent"):
        main(["nav", "--evaluate", "--agent", str(tmp_path / "nope.pt"), "--maps", str(maze_dir), "--json"])
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(SystemExit, match="checkpoint"):
        main(["nav", "--evaluate", "--agent", str(bad), "--maps", str(maze_dir), "--json"])


def test_tiny_train_and_collect_write_results_with_provenance(tmp_path, capsys, maze_dir):
    runs, out = tmp_path / "runs", tmp_path / "out"
    argv = ["nav", "--runs", "stage5_n10", "--run-root", str(runs), "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    names = ["stages.json", "unseen.json", "planning.json", "curves.json", "baselines.json"]
    for n in names + ["checkpoints/stage5_n10.pt"]:
        side = json.loads(Path(str(out / n) + SIDECAR_SUFFIX).read_text())
        assert all(k in side for k in REQUIRED_PROVENANCE), n
    curves = json.loads((out / "curves.json").read_text())["runs"]["stage5_n10"]
    spec = protocols.QUICK_RUNS["stage5_n10"]
    assert curves["env_steps"] == spec.budget_steps == len(curves["history"]) * spec.n_envs * spec.episode_steps
    unseen = json.loads((out / "unseen.json").read_text())
    trained = [r for r in unseen["rows"] if r["kind"] == "trained"]
    assert len(trained) == len(protocols.CONDITIONS) and {r["run"] for r in trained} == {"stage5_n10"}
    assert {r["agent"] for r in unseen["rows"] if r["kind"] == "baseline"} == set(protocols.BASELINES)
    assert all(len(r["maps"]) == protocols.QUICK_SIZES.n_test_maps for r in unseen["rows"])
    planning = json.loads((out / "planning.json").read_text())
    assert {r["planning_map"] for r in planning["rows"]} == set(protocols.PLANNING)
    assert all("shortest_path_choice" in r["mean"] for r in planning["rows"])
    assert planning["thesis"]["square"] == {"mean": 0.504, "std": 0.128}
    # the committed checkpoint copy runs through the evaluation command
    capsys.readouterr()
    res = _evaluate_json(capsys, "--agent", str(out / "checkpoints" / "stage5_n10.pt"), "--maps", str(maze_dir))
    assert set(res["mean"]) == KEYS and res["agent"] == "NavA3C+D1D2L"
    # rerunning resumes a finished run (no more steps) and reuses the cached evaluations
    assert main(argv) == 0
    again = json.loads((out / "curves.json").read_text())["runs"]["stage5_n10"]
    assert again["env_steps"] == curves["env_steps"] and again["history"] == curves["history"]
    assert json.loads((out / "unseen.json").read_text())["rows"] == unseen["rows"]
    # collecting other runs keeps this run's collected checkpoint and its (cached) rows
    protocols.collect(runs, out, full=False, names=["stage1_m0091"], echo=False)
    assert json.loads((out / "unseen.json").read_text())["rows"] == unseen["rows"]
    # without the ablation the trained agent meets the unseen maps under the training condition only
    protocols.collect(runs, tmp_path / "out2", full=False, names=["stage5_n10"], ablation=False, echo=False)
    rows = json.loads((tmp_path / "out2" / "unseen.json").read_text())["rows"]
    assert [r["condition"] for r in rows if r["kind"] == "trained"] == [protocols.CONDITIONS[0]]


def test_collect_keeps_the_rows_of_a_run_whose_folder_is_gone(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "out"
    protocols.train_run(protocols.QUICK_RUNS["stage5_n10"], runs, progress=False, echo=False)
    protocols.collect(runs, out, full=False, echo=False)
    files = ("stages", "unseen", "planning", "curves")
    before = {f: json.loads((out / f"{f}.json").read_text()) for f in files}
    prov0 = json.loads((out / ("unseen.json" + SIDECAR_SUFFIX)).read_text())
    assert prov0["carried_over"] == {}

    def trained(d):
        return [r for r in d["rows"] if r["kind"] == "trained"]

    for _ in range(2):  # an empty run root (the run folders lost), twice: carried rows stay verbatim
        protocols.collect(tmp_path / "new_root", out, full=False, echo=False)
        after = {f: json.loads((out / f"{f}.json").read_text()) for f in files}
        for f in ("stages", "unseen", "planning"):
            rows = trained(after[f])
            assert rows and all(r.pop("carried_over") is True for r in rows)
            assert rows == trained(before[f]), f
        run = after["curves"]["runs"]["stage5_n10"]
        assert run.pop("carried_over") is True and run == before["curves"]["runs"]["stage5_n10"]
        assert run["history"] and after["unseen"]["runs"]["stage5_n10"]["env_steps"] == run["env_steps"] > 0
        never = after["curves"]["runs"]["stage1_m0091"]  # never trained: nothing to carry
        assert never["env_steps"] == 0 and "carried_over" not in never
        origin = json.loads((out / ("unseen.json" + SIDECAR_SUFFIX)).read_text())["carried_over"]
        assert set(origin) == {"stage5_n10"}
        assert {k: origin["stage5_n10"]["unseen.json"][k] for k in ("git_commit", "date")} == \
            {k: prov0[k] for k in ("git_commit", "date")}  # the file they came from, kept when carried again
    # the training command's curves.json keeps the run too
    protocols.write_curves(tmp_path / "new_root", out, full=False)
    assert json.loads((out / "curves.json").read_text())["runs"]["stage5_n10"]["history"] == run["history"]
    # without its run folder but with the copy collect kept (run_root/_collected), the run is evaluated again
    shutil.rmtree(runs / "stage5_n10")
    protocols.collect(runs, out, full=False, echo=False)
    again = json.loads((out / "unseen.json").read_text())
    assert trained(again) == trained(before["unseen"])  # evaluated (cached), not carried
    assert json.loads((out / ("unseen.json" + SIDECAR_SUFFIX)).read_text())["carried_over"] == {
        "stage5_n10": {"curves.json": origin["stage5_n10"]["curves.json"]}}  # only the run entry, with history


def test_baselines_only_collect_needs_no_checkpoint(tmp_path):
    paths = protocols.collect(tmp_path / "runs", tmp_path / "out", full=False, names=["stage1_m0091"],
                              baselines_only=True, echo=False)
    stages = json.loads((tmp_path / "out" / "stages.json").read_text())
    assert {r["kind"] for r in stages["rows"]} == {"baseline"}
    assert {(r["stage"], r["eval_set"]) for r in stages["rows"]} == {(1, "train_map"), (5, "static_maps")}
    assert not any("checkpoints" in str(p) for p in paths)


def test_run_specs_follow_section_5_4_1():
    full = protocols.plan(True)
    assert [s.name for s in full[:2]] == ["stage1_m0091", "stage5_n1000"]  # the priority order
    assert sorted(s.n_train_maps for s in full if s.stage == 5) == [1, 10, 100, 500, 1000]
    assert {s.stage for s in full if s.map_ids is not None} == {1, 2, 3, 4}
    assert all(len(s.map_ids) == 1 and s.map_ids[0] in mazes.STATIC_MAP_IDS for s in full if s.stage <= 4)
    assert all(s.map_ids == (mazes.STATIC_MAP_IDS[0],) for s in full if 2 <= s.stage <= 4)
    assert {s.map_ids for s in full if s.stage == 1} == {(m,) for m in mazes.STATIC_MAP_IDS}  # all 10 static maps
    assert all(s.maze_size == 9 and s.episode_steps == 1200 for s in full)
    with pytest.raises(ValueError, match="unknown run"):
        protocols.plan(True, ["stage9"])


def test_maze_by_index_is_the_maze_set():
    ref = mazes.generate_maze_set(3)
    assert [protocols.maze_by_index(i) for i in range(3)] == ref
    assert [m.name for m in ref] == [protocols.maze_by_index(i).name for i in range(3)]
    assert protocols.test_mazes(2)[0].name == "nav-9-0-1000"
