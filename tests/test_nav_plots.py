"""navlit.nav.plots: the verdict, maze statistics, attention share, result grouping and loading."""

import json
import math

import numpy as np
import pytest

from navlit import config
from navlit.nav import NavA3C, Maze, NavConfig, generate_maze, plots
from navlit.nav.agents import OracleAgent
from navlit.results import provenance, write_result


def _summary(**metrics):
    """An evaluation dict with mean/std/n per metric from (mean, std, n) triples."""
    return {"mean": {k: v[0] for k, v in metrics.items()}, "std": {k: v[1] for k, v in metrics.items()},
            "n": {k: v[2] for k, v in metrics.items()}}


WALL = _summary(latency_1_gt_1=(1.6, 1.0, 100), distance_inefficiency=(3.0, 2.0, 100))
ORACLE = _summary(latency_1_gt_1=(1.0, 0.5, 100), distance_inefficiency=(0.96, 0.01, 100))


def test_verdict_an_agent_that_beats_the_wall_follower_and_nears_the_oracle_exploits():
    agent = _summary(latency_1_gt_1=(2.5, 1.0, 100), distance_inefficiency=(1.2, 0.3, 100))
    v = plots.exploitation_verdict(agent, WALL, ORACLE)
    # margin = (2.5 - 1.6) / sqrt(1/100 + 1/100) = 0.9 / 0.1414
    assert v["latency_margin"] == pytest.approx(0.9 / math.sqrt(0.02))
    assert v["latency_beats_wall"] and v["latency_above_1"] and v["ineff_near_oracle"] and v["exploits"]
    assert plots.verdict_sentence(v).endswith("it exploits the map.")


def test_verdict_a_latency_above_1_alone_is_not_exploitation():
    agent = _summary(latency_1_gt_1=(1.7, 1.0, 100), distance_inefficiency=(2.5, 1.0, 100))
    v = plots.exploitation_verdict(agent, WALL, ORACLE)
    assert v["latency_above_1"] is True  # 1.7 - 2 * 0.1 > 1
    assert v["latency_beats_wall"] is False and v["ineff_near_oracle"] is False and not v["exploits"]
    assert "no evidence" in plots.verdict_sentence(v)


def test_verdict_undefined_with_too_few_two_hit_episodes():
    agent = _summary(latency_1_gt_1=(None, None, 1), distance_inefficiency=(None, None, 0))
    v = plots.exploitation_verdict(agent, WALL, ORACLE)
    assert v["latency_beats_wall"] is None and v["ineff_near_oracle"] is None and v["exploits"] is False
    assert "too few episodes" in plots.verdict_sentence(v)


def _room(n_open: int) -> Maze:
    walls = np.ones((n_open + 2, n_open + 2), bool)
    walls[1:-1, 1:-1] = False
    return Maze(walls=walls, goals=[[1, 1]], spawns=[[n_open, n_open]], apples=np.zeros((0, 2)), textures=None)


def test_maze_stats_counts_independent_cycles():
    # a k×k open room: k² cells, 2k(k-1) edges, one component -> (k-1)² loops
    s = plots.maze_stats([_room(4), _room(3)])
    assert s["open cells"] == pytest.approx((16 + 9) / 2)
    assert s["loops"] == pytest.approx((9 + 4) / 2)
    perfect = plots.maze_stats([generate_maze(9, seed=k, extra_openings=0) for k in range(5)])
    assert perfect["loops"] == 0.0  # a DFS maze is a tree
    assert plots.maze_stats([generate_maze(9, seed=1)])["loops"] == 3.0  # 3 extra openings, 3 loops
    with pytest.raises(ValueError, match="empty"):
        plots.maze_stats([])


def test_central_share():
    assert plots.central_share(np.ones((2, 84, 84)))[0] == pytest.approx(1 / 3)
    a = np.zeros((1, 84, 84))
    a[:, :, 40:44] = 1.0
    assert plots.central_share(a)[0] == 1.0
    assert np.isnan(plots.central_share(np.zeros((1, 8, 9)))[0])
    with pytest.raises(ValueError, match="attention must be"):
        plots.central_share(np.ones((84, 84)))


def test_layer_rows_are_read_from_the_model():
    net = NavA3C()
    assert len(plots.draw_network(net).axes[0].patches) == 12  # one box per block of Fig 5.2
    rows = plots.layer_rows(net)
    assert sum(r["parameters"] for r in rows) == sum(p.numel() for p in net.parameters())
    by = {r["layer"]: r for r in rows}
    assert by["encoder conv 1"]["output"] == "20×20×16" and by["encoder conv 2"]["output"] == "9×9×32"
    assert by["policy π"]["output"] == "4" and by["D2 depth logits"]["output"] == "512"


def test_record_episode_follows_the_env():
    m = generate_maze(9, seed=3)
    rec = plots.record_episode(OracleAgent(), m, NavConfig.stage(4, episode_steps=200), seed=0)
    assert rec["frames"].shape == (200, 84, 84, 3) and rec["frames"].dtype == np.uint8
    assert rec["depth"].shape == (200, 84, 84) and rec["spawned"][0]
    hits = np.flatnonzero(rec["goal_hit"])
    assert len(hits) >= 1 and rec["spawned"][hits[0] + 1]  # a hit is followed by a respawn
    assert plots.top_view(rec, 10).shape == (9 * 16, 9 * 16, 3)
    with pytest.raises(ValueError, match="steps must lie"):
        plots.record_episode(OracleAgent(), m, NavConfig.stage(4, episode_steps=20), steps=21)


def _row(agent, kind, stage, eval_set, maps, n_train=None, cond=(True, True), **extra):
    s = _summary(reward=(1.0, 0.1, 2))
    return {"agent": agent, "kind": kind, "run": None, "stage": stage, "n_train_maps": n_train,
            "eval_set": eval_set, "condition": {"apples": cond[0], "random_textures": cond[1]},
            "env_steps": 10, "budget_steps": 20, "episodes": 2, **s,
            "maps": [{"map": f"nav-9-0-{i:04d}", **s} for i in maps], **extra}


def test_stage_panels_and_unseen_curves_group_rows():
    stages = {"rows": [_row("oracle", "baseline", 1, "train_map", [91]),
                       _row("NavA3C+D1D2L", "trained", 1, "train_map", [91], 1),
                       _row("NavA3C+D1D2L", "trained", 5, "static_maps", [91, 138], 1000),
                       _row("wall-follower", "baseline", 5, "static_maps", [91, 138])]}
    second = _row("NavA3C+D1D2L", "trained", 1, "train_map", [91], 1)
    stages["rows"][1]["run"], second["run"] = "stage1_m0091", "stage1_m0091_lr1e-4"
    other_map = _row("NavA3C+D1D2L", "trained", 1, "train_map", [138], 1)
    other_map["run"] = "stage1_m0138"
    stages["rows"] += [second, other_map]
    p = plots.stage_panels(stages)
    assert list(p["stage 1: static goal, static spawn"]) == ["NavA3C+D1D2L", "NavA3C+D1D2L [stage1_m0091_lr1e-4]",
                                                             "oracle"]
    # a stage-1 run on another static map is the same agent (a second run only on the same map is apart)
    assert list(p["stage 1: static goal, static spawn"]["NavA3C+D1D2L"]) == ["map 91", "map 138"]
    assert list(p) == ["stage 1: static goal, static spawn", "stage 5: random maze (1000 training maps)"]
    assert list(p["stage 5: random maze (1000 training maps)"]["wall-follower"]) == ["map 91", "map 138"]
    text = plots.stage_sentences(p)
    assert "ours 1.0 / n/a / n/a / n/a; ours [stage1_m0091_lr1e-4] 1.0" in text and "oracle 1.0" in text
    unseen = {"rows": [_row("NavA3C+D1D2L", "trained", 5, "unseen", [1000], 10),
                       _row("NavA3C+D1D2L", "trained", 5, "unseen", [1000], 100),
                       _row("NavA3C+D1D2L", "trained", 5, "unseen", [1000], 10, cond=(False, True)),
                       _row("oracle", "baseline", 5, "unseen", [1000]),
                       _row("oracle", "baseline", 5, "unseen", [1000], cond=(False, False))]}
    curves, refs = plots.unseen_curves(unseen)
    assert list(curves) == ["apples, random textures (as trained)", "no apples"]
    assert sorted(curves["apples, random textures (as trained)"]) == [10, 100]
    assert refs["oracle"]["condition"] == {"apples": True, "random_textures": True}


def test_planning_rows_set_ours_beside_the_thesis():
    r = _row("NavA3C+D1D2L", "trained", 1, "planning", [0], 1000, planning_map="square")
    r["mean"]["shortest_path_choice"], r["std"]["shortest_path_choice"] = 0.5, 0.25
    r["n"]["shortest_path_choice"] = 90
    rows = plots.planning_rows({"maps": ["square"], "rows": [r]})
    assert rows == [{"map": "square", "thesis (1000 maps)": "50.4 ± 12.8 %",
                     "ours (1000 maps)": "50.0 ± 25.0 % (90)"}]
    assert "50.0 ± 25.0 %" in plots.planning_sentence({"maps": ["square"], "rows": [r], "thesis": {}})


def test_load_results_prefers_committed_and_falls_back_to_quick_files(tmp_path, monkeypatch):
    monkeypatch.setattr(config, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(config, "REPO_ROOT", tmp_path)
    prov = provenance(wall_time_s=0.0, seeds=[0])
    write_result(tmp_path / "results" / "nav" / "stages.json", {"rows": [], "src": "committed"}, prov)
    write_result(tmp_path / "_build" / "results" / "nav" / "stages.json", {"rows": [], "src": "quick"}, prov)
    write_result(tmp_path / "_build" / "results" / "nav" / "unseen.json", {"rows": [], "src": "quick"}, prov)
    found = plots.load_results(quick_fallback=True)
    assert found["stages.json"][0]["src"] == "committed" and found["stages.json"][2] == "committed"
    assert found["unseen.json"][2] == "quick" and "planning.json" not in found
    assert "unseen.json" not in plots.load_results(quick_fallback=False)
    text = plots.status_sentence(found, None)
    assert "`planning.json`" in text and "Quick-mode" in text


def test_run_rows_status():
    curves = {"runs": {"a": {"stage": 1, "n_train_maps": 1, "env_steps": 0, "budget_steps": 10, "wall_s": 0.0},
                       "b": {"stage": 5, "n_train_maps": 10, "env_steps": 5, "budget_steps": 10, "wall_s": 36.0,
                             "steps_per_s": 0.14}}}
    rows = plots.run_rows(json.loads(json.dumps(curves)))
    assert [r["status"] for r in rows] == ["not started", "partial"]
    assert rows[1]["% of budget"] == 50.0 and rows[1]["hours"] == 0.01


def test_verdict_report_names_the_source_and_the_same_map_contrast():
    good = _summary(latency_1_gt_1=(2.5, 1.0, 100), distance_inefficiency=(1.2, 0.3, 100))
    bad = _summary(latency_1_gt_1=(1.6, 1.0, 100), distance_inefficiency=(2.9, 1.0, 100))
    verdicts = {n: plots.exploitation_verdict(s, WALL, ORACLE) for n, s in ((10, bad), (1000, bad))}
    text = plots.verdict_report(verdicts, "committed", True)
    assert "no evidence of map exploitation" in text and "partial runs" in text
    stages = {"rows": [{"kind": "trained", "stage": 4, "run": "stage4_m0091", **good},
                       {"kind": "baseline", "stage": 4, "agent": "wall-follower", **WALL},
                       {"kind": "baseline", "stage": 4, "agent": "oracle", **ORACLE}]}
    text = plots.verdict_report({}, "quick", False, stages)
    assert text.startswith("No trained stage-5 agent")
    assert "stage4_m0091" in text and "exploits the map" in text


# ------------------------------------------------------------------------------ Fig 5.6: planning-map paths
SHORT = NavConfig.stage(1, episode_steps=400)


@pytest.fixture(scope="module")
def pmaps():
    from navlit.nav import planning_maps

    return planning_maps()


def test_planning_paths_cut_the_episode_into_its_trips(pmaps):
    from navlit.nav.agents import make_agent
    from navlit.nav.evaluate import run_episodes
    from navlit.nav.metrics import shortest_path_choice

    m = pmaps["square"]
    p = plots.planning_paths("wall-follower", m, episodes=2, config=SHORT, seed=5)
    assert p["agent"] == "wall-follower" and p["episodes"] == 2 and p["steps"] == 400
    # the same episodes, run directly: the trips partition every episode's positions, in order
    seeds = np.random.SeedSequence(5).spawn(2)
    agent_seed = int(np.random.SeedSequence([5, 0]).generate_state(1, np.uint32)[0])
    traces = run_episodes(make_agent("wall-follower"), [m, m], SHORT, seeds, agent_seed)
    for e, tr in enumerate(traces):
        mine = [t for t in p["trips"] if t["episode"] == e]
        assert [t["trip"] for t in mine] == list(range(len(mine)))
        np.testing.assert_array_equal(np.concatenate([t["xy"] for t in mine]), tr.xy)
        assert sum(t["reached"] for t in mine) == int(tr.goal_hit.sum())
        right, decided = shortest_path_choice(tr)  # all trips: the count planning.json uses
        assert sum(t["choice"] == 1 for t in mine) == right
        assert sum(t["choice"] >= 0 for t in mine) == decided
    for t in p["trips"]:  # every trip starts on the spawn cell; a reached one ends beside the goal
        assert tuple(np.floor(t["xy"][0, ::-1]).astype(int)) == tuple(m.spawns[0])
        if t["reached"]:
            assert np.abs(np.floor(t["xy"][-1, ::-1]) - m.goals[0]).max() <= 1
    later = [t for t in p["trips"] if t["trip"] >= 1]
    assert p["decided"] == sum(t["choice"] >= 0 for t in later)
    assert p["shortest"] == sum(t["choice"] == 1 for t in later)


def test_planning_paths_oracle_always_shortest_left_hand_rule_never_on_the_wrench(pmaps):
    for name in ("square", "wrench", "goal"):
        p = plots.planning_paths("oracle", pmaps[name], config=SHORT)
        assert p["decided"] >= 1 and p["shortest"] == p["decided"], name
        assert all(t["choice"] == 1 for t in p["trips"] if t["reached"])
    # Wrench: goal top right, the junction at the top of the stem; turning left there is the long way
    w = plots.planning_paths("wall-follower", pmaps["wrench"], config=SHORT)
    assert w["decided"] >= 1 and w["shortest"] == 0
    rows = plots.planning_path_rows({"wrench": {"wall-follower": w}})
    assert rows[0]["shortest %"] == 0.0 and rows[0]["decided"] == w["decided"]
    fig = plots.plot_planning_paths({"wrench": {"wall-follower": w, "oracle": p}})
    assert len(fig.axes) == 2 and f"0/{w['decided']} shortest" in fig.axes[0].get_title()


def test_planning_paths_are_deterministic_and_check_their_input(pmaps):
    a = plots.planning_paths("random", pmaps["goal"], episodes=2, config=SHORT, seed=3)
    b = plots.planning_paths("random", pmaps["goal"], episodes=2, config=SHORT, seed=3)
    assert len(a["trips"]) == len(b["trips"])
    for ta, tb in zip(a["trips"], b["trips"]):
        np.testing.assert_array_equal(ta["xy"], tb["xy"])
    with pytest.raises(ValueError, match="episodes must be"):
        plots.planning_paths("oracle", pmaps["goal"], episodes=0)
    with pytest.raises(TypeError, match="maze must be a Maze"):
        plots.planning_paths("oracle", pmaps["goal"].walls)
    with pytest.raises(TypeError, match="config must be"):
        plots.planning_paths("oracle", pmaps["goal"], config={"episode_steps": 10})
    with pytest.raises(ValueError, match="unknown agent"):
        plots.planning_paths("planner", pmaps["goal"])
    with pytest.raises(ValueError, match="paths must map"):
        plots.plot_planning_paths({})


def test_planning_paths_sentence_counts_and_quotes_the_file(pmaps):
    w = plots.planning_paths("wall-follower", pmaps["wrench"], config=SHORT)
    o = plots.planning_paths("oracle", pmaps["wrench"], config=SHORT)
    r = _row("NavA3C+D1D2L", "trained", 1, "planning", [0], 1000, planning_map="wrench")
    r["mean"]["shortest_path_choice"], r["std"]["shortest_path_choice"] = 0.25, 0.5
    text = plots.planning_paths_sentence({"wrench": {"wall-follower": w, "oracle": o}}, "ckpt",
                                         {"episodes": 100, "rows": [r]})
    assert text.startswith("In this episode of 400 steps per map (NavA3C+D1D2L: ckpt)")
    assert f"wall follower: 0 of {w['decided']} on the wrench map, 0 %" in text
    assert f"oracle: {o['decided']} of {o['decided']} on the wrench map, 100 %" in text
    assert "Over the 100 episodes per map of `planning.json`, the agent trained on 1000 maps chose the " \
           "shortest route 25.0 ± 50.0 % on the wrench map" in text
    with pytest.raises(ValueError, match="paths is empty"):
        plots.planning_paths_sentence({}, "x")


def _bench(a2c=2_000.0, a3c=1_000.0, peer=None):
    rows = [{"metric": "env_fps", "value": 30_000.0, "cpu_rate": 40_000.0, "unit": "frames/s", "target": 20_000,
             "meets_target": True, "load_avg_1m": 3.0, "setup": "one env"},
            {"metric": "vec_env_fps", "value": 50_000.0, "cpu_rate": 55_000.0, "unit": "env-steps/s per core",
             "load_avg_1m": 5.0},
            {"metric": "train_steps_per_s", "value": a2c, "cpu_rate": 600.0, "unit": "env-steps/s", "target": 1_000,
             "meets_target": a2c >= 1_000, "load_avg_1m": 4.0},
            {"metric": "a3c_steps_per_s", "value": a3c, "cpu_rate": 400.0, "unit": "env-steps/s", "load_avg_1m": 4.0},
            {"metric": "vizdoom_fps", "value": peer, "cpu_rate": peer, "unit": "frames/s", "load_avg_1m": 4.0,
             **({} if peer else {"status": "not available: vizdoom is not installed (pip install vizdoom)"})},
            {"metric": "peers", "value": {}, "unit": "frames/s"}]
    if peer:
        rows.append({"metric": "ratio_vs_fastest_peer", "value": 30_000.0 / peer, "cpu_ratio": 40_000.0 / peer,
                     "peer": "vizdoom", "target": 5.0, "meets_target": 30_000.0 / peer >= 5})
    else:
        rows.append({"metric": "ratio_vs_fastest_peer", "value": None, "unit": "x",
                     "status": "not available: no peer measured"})
    return {"rows": rows}


def test_bench_sentence_reads_targets_loads_and_the_faster_trainer():
    prov = {"date": "2026-12-16T20:00:00+00:00", "machine": {"cores": 2, "cpu": "AMD EPYC", "load_avg_1m": 4.0}}
    text = plots.bench_sentence(_bench(peer=4_000.0), prov)
    assert "at a load average of 3.0–5.0" in text and "on 2 cores (AMD EPYC)" in text
    assert "other jobs shared the cores" in text and "than on an idle machine" in text
    quiet = _bench(peer=4_000.0)
    for row in quiet["rows"]:
        if "load_avg_1m" in row:
            row["load_avg_1m"] = 0.5
    assert "at a load average of 0.5, i.e. on an otherwise idle machine." in plots.bench_sentence(quiet, prov)
    assert "other jobs shared" not in plots.bench_sentence(quiet, prov)
    assert "30,000 frames/s wall clock (40,000 per CPU second): it meets the 20,000 frames/s target" in text
    assert ("navlit is 7.5× the fastest peer (vizdoom) on the wall clock and 10.0× per CPU second: it meets the 5× "
            "target on the wall clock and meets it per CPU second.") in text
    assert "ViZDoom runs as two processes" in text
    # 600 env-steps per CPU second x 2 cores = 1,200 >= 1,000
    assert "it meets the 1,000 target on the wall clock; per CPU second times the 2 cores" in text
    assert "A2C is 2.0× faster here on the wall clock, and 600 against 400 env-steps per CPU second" in text
    assert "is also the trainer" in text
    pairs = _bench(peer=4_000.0)
    pairs["rows"].append({"metric": "ratio_interleaved_vizdoom", "value": 9.0, "min": 8.0, "max": 12.0,
                          "repeats": 9, "cpu_ratio": 4.5, "target": 5.0, "unit": "x"})
    assert ("Timed in 9 back-to-back pairs on the same core, so that both see the same load, navlit is 9.0× "
            "ViZDoom on the wall clock (pairs 8.0–12.0×) and 4.5× per CPU second: it meets the 5× target on the "
            "wall clock and misses it per CPU second.") in plots.bench_sentence(pairs, prov)
    assert "share of the core" not in plots.bench_sentence(pairs, prov)  # CPU ratio below the wall one
    pairs["rows"][-1]["cpu_ratio"] = 27.0
    assert "In those pairs ViZDoom's chunks got 3.0× the share of the core that ours got" in \
        plots.bench_sentence(pairs, prov)
    slow = plots.bench_sentence(_bench(a2c=500.0, a3c=800.0), prov)
    assert "ViZDoom is not available: vizdoom is not installed" in slow
    assert "The ratio to the peers is not available: no peer measured." in slow
    assert "it misses the 1,000 target" in slow and "A3C is 1.6× faster here" in slow
    assert "ViZDoom runs as two processes" not in slow
    assert "is not faster but is the trainer that resumes" in slow
    close = _bench(a2c=1_000.0, a3c=950.0)
    close["rows"][2]["spread_pct"] = 20.0
    assert "the two are about as fast here: 1.05× apart on the wall clock, within the 20 % spread" in \
        plots.bench_sentence(close, prov)
    rows = plots.bench_rows(_bench())
    assert [r["key"] for r in rows] == ["env_fps", "vec_env_fps", "train_steps_per_s", "a3c_steps_per_s",
                                        "vizdoom_fps"]
    assert rows[0]["wall-clock rate"] == "30,000" and rows[0]["per CPU second"] == "40,000"
    assert rows[-1]["wall-clock rate"] == "–" and rows[-1]["setup"].startswith("not available")


def test_sem_bars_of_a_nonnegative_metric_stay_above_zero():
    from navlit.nav.metrics import summarize

    rng = np.random.default_rng(0)
    samples = [rng.exponential(1.0, 5), np.array([0, 0, 0, 7.0]), np.array([3.0]), rng.lognormal(0, 2, 100)]
    for a in samples:
        s = summarize([{"latency_1_gt_1": v} for v in a], keys=("latency_1_gt_1",))
        e = plots.sem(s, "latency_1_gt_1")
        assert e == pytest.approx(a.std() / np.sqrt(len(a)))
        assert s["mean"]["latency_1_gt_1"] - e >= -1e-12
    assert a.mean() - a.std() < 0  # where mean ± std would leave the range
    # undefined metric (no two-hit episode): no bar
    assert plots.sem({"mean": {"k": None}, "std": {"k": None}, "n": {"k": 0}}, "k") == 0.0
    # the Fig 5.5 helper draws exactly these bars
    row = {"mean": {"latency_1_gt_1": 1.0}, "std": {"latency_1_gt_1": 2.0}, "n": {"latency_1_gt_1": 4}}
    fig = plots.plot_training_maps({"as trained": {1: row, 10: row}}, keys=("latency_1_gt_1",))
    (bars,) = fig.axes[0].containers[0].lines[2]
    assert np.allclose([seg[:, 1] for seg in bars.get_segments()], [[0.0, 2.0], [0.0, 2.0]])  # 1 ± 2/√4


def test_stage1_map_rows_put_each_map_beside_its_baselines():
    def row(agent, kind, m, hits, run=None):
        r = _row(agent, kind, 1, "train_map", [m], 1 if kind == "trained" else None)
        r["mean"]["goal_hits"], r["std"]["goal_hits"], r["run"] = hits, 0.5, run
        return r

    stages = {"rows": [row("NavA3C+D1D2L", "trained", 91, 6.0, "stage1_m0091"),
                       row("NavA3C+D1D2L", "trained", 138, 1.0, "stage1_m0138"),
                       row("NavA3C+D1D2L", "trained", 91, 0.0, "stage1_m0091_lr1e-4"),
                       *[row("wall-follower", "baseline", m, 2.0) for m in (91, 138, 154)],
                       *[row("oracle", "baseline", m, 10.0) for m in (91, 138, 154)]]}
    t = plots.stage1_map_rows(stages, keys=("goal_hits",))
    assert [(r["map"], r["run"]) for r in t] == [("map 91", "stage1_m0091"), ("map 138", "stage1_m0138")]
    assert t[0]["ours: goal hits"] == "6.00 ± 0.50" and t[1]["oracle: goal hits"] == "10.00 ± 0.50"
    s = plots.stage1_map_sentence(stages)
    assert "on 2 static maps (10 env steps per run)" in s and "3.5 times" in s
    assert "wall follower on 1 of the 2 maps and at least half the oracle's on 1." in s
    assert "No stage-1 run" in plots.stage1_map_sentence({"rows": stages["rows"][3:]})
