"""navlit.hybrid.claims: the Chapter 7 conclusions checked against the result files — each verdict
rule on synthetic result files (reproduced / not / missing), every chapter present, the committed
files measured; and the Chapter 7 tables and architecture figure of navlit.hybrid.plots."""

import json
import math

import matplotlib
import pytest

matplotlib.use("Agg")

from navlit.hybrid import claims, plots  # noqa: E402
from navlit.hybrid.claims import CLAIMS, NOT_MEASURED, claims_table  # noqa: E402


# ------------------------------------------------------------------------ synthetic result files
def _row(agent, kind, *, lat=(1.0, 0.1, 100), ineff=1.0, hits=5.0, spc=None, planning_map=None, stage=5,
         eval_set="unseen", n_train_maps=None, run=None):
    mean = {"reward": 10.0 * hits, "goal_hits": hits, "latency_1_gt_1": lat[0], "distance_inefficiency": ineff}
    std = {"reward": 1.0, "goal_hits": 1.0, "latency_1_gt_1": lat[1], "distance_inefficiency": 0.1}
    n = {k: lat[2] for k in mean}
    if spc is not None:
        mean["shortest_path_choice"], std["shortest_path_choice"], n["shortest_path_choice"] = spc, 0.05, 100
    r = {"agent": agent, "kind": kind, "run": run, "stage": stage, "n_train_maps": n_train_maps, "eval_set": eval_set,
         "condition": {"apples": True, "random_textures": True}, "mean": mean, "std": std, "n": n}
    if planning_map:
        r["planning_map"] = planning_map
    return r


def _history(successes, rewards_per_epoch):
    return [{"epoch": k + 1, "success_rate": s, "reward_computations": rewards_per_epoch * (k + 1)}
            for k, s in enumerate(successes)]


def world(good: bool) -> dict:
    """Result files in which every claim holds (``good``) or none does."""
    g = good
    ds = {}
    for name in ("cave", "hospital_section"):
        ds[name] = {
            "speedup_over_mh_heat": {"bp_sum_sequential": 50.0 if g else None, "bp_sum_gsm": 1e6, "dd": None,
                                     "mh": 1.0},
            "reach": {"dd": 3.0 if g else None},
            "best_energy": {"bp_sum_sequential": 100.0, "bp_sum_gsm": 0.1, "dd": 99.0 if g else 101.0,
                            "dd_ls": 98.0},
            "scores": {"inverse": {"f1": 0.7}, "bp_sum_random": {"f1": 0.8 if g else 0.6},
                       "dd": {"f1": 0.8 if g else 0.6}},
        }
    ds["intel"] = {**ds["cave"], "scores": {"inverse": None, "dd": None, "bp_sum_random": None}}
    files = {("mapping", "summary.json"): {"datasets": ds}}
    files[("mutloc", "grid.json")] = {"summary": {
        "localization": {"mutual_refined": {"median_trans_m": 0.01}, "aruco": {"median_trans_m": 0.2 if g else 0.005}},
        "reconstruction": {"mutual_refined": {"mean_nn_m": 0.1}, "sfm_oracle": {"mean_nn_m": 0.2 if g else 0.05},
                           "sfm": {"mean_nn_m": 0.3 if g else 0.06}}}}
    subsets = ("Dynamic & occluded", "Occluded", "Dynamic", "All")
    files[("occlusion", "association.json")] = {"table": {
        "Ours": {"hard": {s: 0.1 if g else 0.5 for s in subsets}},
        **{b: {"hard": {s: 0.2 for s in subsets}} for b in ("BBox", "BM", "RAS")}}}
    files[("occlusion", "association_detector.json")] = files[("occlusion", "association.json")]
    loc = {"Initialization": {"t": 2.0, "dim": 0.5}}
    for c in ("trackNoOcc+detectNoOcc", "trackNoOcc+detect", "track+detectNoOcc"):
        loc[c] = {"t": 1.8 if g else 2.5, "dim": 0.4 if g else 0.6}
    loc["track+detect"] = {"t": 1.5 if g else 3.0, "dim": 0.4 if g else 0.6}
    files[("occlusion", "localization.json")] = {"table": loc}
    # Chapter 5: a wall follower with Latency 1.0 and Distance-inefficiency 3, an oracle with 1.0 / 1.0
    refs = lambda **kw: [_row("wall-follower", "baseline", lat=(1.0, 0.5, 100), ineff=3.0, **kw),  # noqa: E731
                         _row("oracle", "baseline", lat=(1.0, 0.1, 100), ineff=1.0, **kw)]
    exploit = dict(lat=(2.0, 0.5, 100), ineff=1.2)
    no_exploit = dict(lat=(1.0, 0.5, 100), ineff=3.5)
    files[("nav", "stages.json")] = {"rows": [
        _row("NavA3C+D1D2L", "trained", stage=3, eval_set="train_map", n_train_maps=1, run="stage3",
             **(exploit if g else no_exploit)), *refs(stage=3, eval_set="train_map")]}
    nav_maps = {"square": 0.5, "wrench": 0.4, "goal": 0.45} if g else {"square": 0.9, "wrench": 0.95, "goal": 1.0}
    files[("nav", "planning.json")] = {"rows": [
        _row("NavA3C+D1D2L", "trained", spc=v, planning_map=m, stage=1, eval_set="planning", n_train_maps=1000)
        for m, v in nav_maps.items()]}
    files[("nav", "unseen.json")] = {"rows": [
        _row("NavA3C+D1D2L", "trained", n_train_maps=10, **exploit),  # fewer maps: not the one judged
        _row("NavA3C+D1D2L", "trained", n_train_maps=1000, **(no_exploit if g else exploit)), *refs()]}
    files[("hybrid", "unseen.json")] = {"rows": [
        _row("hybrid", "hybrid", lat=(2.0, 1.0, 100) if g else (1.05, 1.0, 100), ineff=0.9 if g else 1.5),
        *refs()]}
    hyb_maps = {"square": 0.95, "wrench": 0.92, "goal": 0.97} if g else {"square": 0.5, "wrench": 0.6, "goal": 0.7}
    files[("hybrid", "planning.json")] = {"rows": [
        _row("hybrid", "hybrid", spc=v, planning_map=m, stage=1, eval_set="planning") for m, v in hyb_maps.items()]}
    for task in ("FetchReach", "FetchPush"):
        files[("gcrl", f"{task}_ours_1cm_w6.json")] = {"runs": [
            {"seed": 0, "history": _history([0.2, 0.6, 0.95] if g else [0.1, 0.2, 0.3], 1000)}]}
        files[("gcrl", f"{task}_her_1cm_w6.json")] = {"runs": [
            {"seed": 0, "history": _history([0.5, 0.92, 0.97], 100_000 if g else 100)}]}
    return files


EXPECTED_GOOD = {c.key: ("met" if c.section == "target" else "reproduced") for c in CLAIMS}
EXPECTED_BAD = {c.key: ("not met" if c.section == "target" else "not reproduced") for c in CLAIMS}


# --------------------------------------------------------------------------------- rule helpers
def test_compare_graded_and_all_or_some_give_the_stated_verdicts():
    assert claims.compare(1.2, "<=", 1.2, "met", "not met") == "met"
    assert claims.compare(1.21, "<=", 1.2, "met", "not met") == "not met"
    assert claims.compare(1.0, ">", 1.0) == "not reproduced"
    assert claims.compare(None, ">", 1.0) == NOT_MEASURED
    assert claims.compare(float("nan"), ">", 1.0) == NOT_MEASURED
    assert [claims.graded(v, 10, 1) for v in (10.0, 9.9, 1.0, None)] == [
        "reproduced", "partly", "not reproduced", NOT_MEASURED]
    assert claims.all_or_some([True, True]) == "reproduced"
    assert claims.all_or_some([True, False, None]) == "partly"
    assert claims.all_or_some([False]) == "not reproduced"
    assert claims.all_or_some([None]) == NOT_MEASURED
    with pytest.raises(ValueError, match="op must be"):
        claims.compare(1.0, "==", 1.0)


# --------------------------------------------------------------------- every claim, both ways
@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.key)
def test_each_rule_reproduced_on_files_where_the_claim_holds(claim):
    row = claims.check_claim(claim, world(True))
    assert row["verdict"] == EXPECTED_GOOD[claim.key], row["navlit"]
    assert row["value"] is not None and math.isfinite(row["value"])


@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.key)
def test_each_rule_not_reproduced_on_files_where_it_fails(claim):
    row = claims.check_claim(claim, world(False))
    assert row["verdict"] == EXPECTED_BAD[claim.key], row["navlit"]


@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.key)
def test_a_missing_file_is_not_measured_never_an_error(claim):
    files = world(True)
    del files[tuple(claim.files[0].split("/", 1))]
    row = claims.check_claim(claim, files)
    assert row["verdict"] == NOT_MEASURED and row["value"] is None
    assert "missing result file" in row["navlit"]


def test_partial_verdicts():
    files = world(True)
    files[("mapping", "summary.json")]["datasets"]["cave"]["reach"]["dd"] = None  # DD misses one dataset
    files[("mutloc", "grid.json")]["summary"]["localization"]["aruco"]["median_trans_m"] = 0.05  # 5x, not 10x
    files[("gcrl", "FetchPush_ours_1cm_w6.json")]["runs"][0]["history"] = _history([0.1, 0.2], 1000)
    rows = {r["key"]: r for r in claims_table(files)}
    assert rows["ch2-faster"]["verdict"] == "partly"
    assert rows["ch3-tenfold"]["verdict"] == "partly" and rows["ch3-tenfold"]["value"] == pytest.approx(5.0)
    assert rows["ch6-no-goal-reward"]["verdict"] == "partly"
    # the hybrid and NavA3C both exploiting the map: the Fig 7.1 hypothesis only partly holds
    bad_nav = world(False)[("nav", "unseen.json")]
    files[("nav", "unseen.json")] = bad_nav
    rows = {r["key"]: r for r in claims_table(files)}
    assert rows["ch7-hybrid"]["verdict"] == "partly"
    assert rows["ch7-drl-no-map"]["verdict"] == "not reproduced"


def test_a_run_too_seldom_at_the_goal_counts_as_not_exploiting():
    files = world(True)
    trained = files[("nav", "stages.json")]["rows"][0]
    trained["n"] = {k: 1 for k in trained["n"]}  # fewer than 2 episodes define Latency 1:>1
    row = claims.check_claim(next(c for c in CLAIMS if c.key == "ch5-same-map"), files)
    assert row["verdict"] == "not reproduced" and "too few goal hits" in row["navlit"]


def test_a_file_without_the_rows_is_not_measured_and_a_bad_format_is_reported():
    files = world(True)
    files[("hybrid", "unseen.json")] = {"rows": []}
    files[("mutloc", "grid.json")] = {"summary": {}}
    rows = {r["key"]: r for r in claims_table(files)}
    assert rows["ch7-target-latency"]["verdict"] == NOT_MEASURED
    assert "not in the results" in rows["ch7-target-latency"]["navlit"]
    assert rows["ch3-tenfold"]["verdict"] == NOT_MEASURED
    assert "unexpected result format" in rows["ch3-tenfold"]["navlit"]


# ------------------------------------------------------------------------------- the table
def test_every_chapter_two_to_seven_has_a_claim_and_the_targets_are_there():
    assert {c.chapter for c in CLAIMS} >= {2, 3, 4, 5, 6, 7}
    assert len({c.key for c in CLAIMS}) == len(CLAIMS)
    targets = [c for c in CLAIMS if c.section == "target"]
    assert [c.key for c in targets] == ["ch7-target-latency", "ch7-target-ineff", "ch7-target-shortest"]
    assert any(c.key == "ch7-drl-no-map" for c in CLAIMS)
    for c in CLAIMS:
        assert c.claim and c.thesis and c.rule and c.files
        assert all("/" in f and f.split("/")[0] in ("mapping", "mutloc", "occlusion", "nav", "gcrl", "hybrid")
                   for f in c.files)


def test_the_committed_files_give_a_measured_row_per_claim():
    rows = claims_table()
    assert [r["key"] for r in rows] == [c.key for c in CLAIMS]
    assert [r["no."] for r in rows] == list(range(1, len(CLAIMS) + 1))
    for r in rows:
        assert r["verdict"] in claims.VERDICTS
        assert r["verdict"] != NOT_MEASURED, (r["key"], r["navlit"])
        assert r["value"] is not None and math.isfinite(r["value"]), r["key"]
    assert claims_table() == rows  # deterministic


def test_an_empty_results_folder_gives_only_not_measured(tmp_path):
    rows = claims_table(tmp_path)
    assert {r["verdict"] for r in rows} == {NOT_MEASURED}
    assert "could not be measured" in claims.verdict_summary(rows)


def test_a_results_folder_is_read_like_the_mapping(tmp_path):
    files = world(True)
    for (chapter, name), data in files.items():
        (tmp_path / chapter).mkdir(exist_ok=True)
        (tmp_path / chapter / name).write_text(json.dumps(data))
    assert claims_table(tmp_path) == claims_table(files)


def test_bad_arguments_raise_clear_errors():
    with pytest.raises(TypeError, match="results must be"):
        claims.loader(3.5)
    with pytest.raises(TypeError, match="claim must be a Claim"):
        claims.check_claim("ch2-faster")
    with pytest.raises(ValueError, match="eval_set must be"):
        claims.agent_rows("train_map")


def test_verdict_summary_counts_the_verdicts():
    rows = claims_table(world(True))
    text = claims.verdict_summary(rows)
    n_thesis = sum(c.section != "target" for c in CLAIMS)
    assert f"Of the thesis' {n_thesis} claims checked here, {n_thesis} are reproduced, 0 partly and 0 not." in text
    assert "The hybrid meets 3 of its 3 targets." in text
    text = claims.verdict_summary(claims_table(world(False)))
    assert f"0 are reproduced, 0 partly and {n_thesis} not" in text and "missed:" in text
    assert claims.verdict_summary([]) == "No claims were checked."


# ----------------------------------------------------------------- agent rows, tables, figure
def test_agent_rows_keep_every_agent_of_the_files_and_add_nava3c():
    files = world(True)
    files[("hybrid", "unseen.json")]["rows"].append(_row("hybrid-learned", "hybrid", lat=(1.5, 0.5, 100)))
    rows = claims.agent_rows("unseen", files)
    assert [r["agent"] for r in rows] == ["hybrid", "wall-follower", "oracle", "hybrid-learned", "NavA3C+D1D2L"]
    assert rows[-1]["n_train_maps"] == 1000  # the run with the most training maps
    table = plots.unseen_table(rows)
    assert [t["agent"] for t in table][-2:] == ["hybrid-learned", "NavA3C+D1D2L (1000 maps)"]
    assert table[0]["Latency 1:>1"] == "2.00 ± 1.00"
    targets = claims.hybrid_targets(rows, claims.agent_rows("planning", files), "hybrid-learned")
    assert targets[0]["met"] is True and targets[2]["met"] is None  # no planning rows for it


def test_planning_table_averages_the_maps():
    rows = claims.agent_rows("planning", world(True))
    table = {t["agent"]: t for t in plots.planning_table(rows)}
    assert table["hybrid"]["square"] == "95.0" and table["hybrid"]["mean %"] == "94.7"
    assert table["NavA3C+D1D2L (1000 maps)"]["mean %"] == "45.0"
    assert claims.agent_rows("planning", {}) == []


def test_architecture_figure_names_the_layers():
    from navlit.hybrid import HybridAgent

    assert plots.layer_names(HybridAgent("bp")) == {"map": "BPMap", "planner": "Planner", "controller": "PurePursuit"}
    ax = plots.architecture_figure(HybridAgent())
    text = " ".join(t.get_text() for t in ax.texts)
    for word in ("InverseModelMap", "Planner", "PurePursuit", "VecNavMazeEnv", "waypoints", "action"):
        assert word in text
    with pytest.raises(TypeError, match="HybridAgent"):
        plots.layer_names("hybrid")


def test_results_sentence_reads_the_rows_and_says_what_is_missing():
    files = world(True)
    text = plots.results_sentence(claims.agent_rows("unseen", files), claims.agent_rows("planning", files))
    assert "Latency 1:>1 is 2.00 ± 0.20 (2 s.e.)" in text and "NavA3C+D1D2L (1000 training maps) has 1.00" in text
    assert "94.7 %" in text
    assert plots.results_sentence([], []) == "The result files hold no hybrid row on the unseen maps yet."


def test_association_claim_is_partly_when_only_accurate_given_cars_give_the_best_error():
    subsets = ("Dynamic & occluded", "Occluded", "Dynamic", "All")
    good = {"table": {"Ours": {"hard": {s: 0.1 for s in subsets}},
                      **{b: {"hard": {s: 0.2 for s in subsets}} for b in ("BBox", "BM", "RAS")}}}
    bad = {"table": {"Ours": {"hard": {s: 0.6 for s in subsets}},
                     **{b: {"hard": {s: 0.2 for s in subsets}} for b in ("BBox", "BM", "RAS")}}}
    claim = next(c for c in CLAIMS if c.key == "ch4-assoc")
    files = {("occlusion", "association.json"): good, ("occlusion", "association_detector.json"): bad}
    row = claims.check_claim(claim, files)
    assert row["verdict"] == "partly"
    assert "detector-level" in row["navlit"]


def test_success_rate_counts_episodes_with_a_goal_hit():
    from navlit.hybrid import plots

    row = {"maps": [{"episodes": 1, "mean": {"goal_hits": h}} for h in (0.0, 1.0, 3.0, 0.0)]}
    assert plots.success_rate(row) == 0.5
    assert plots.success_rate({"maps": [{"episodes": 2, "mean": {"goal_hits": 1.0}}]}) is None
    assert plots.success_rate({}) is None
    assert plots.unseen_table([dict(row, agent="hybrid", mean={}, std={})])[0]["success %"] == "50"
