"""Chapter 6 at the thesis' scale (issue 18): seed tables, partial runs, reward counters in the
results files, collect keeping committed seeds, the queue, torchrun and the scaling protocol."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from navlit.gcrl import plots, protocols

REPO = Path(__file__).resolve().parents[1]


def _hist(successes, counters=True):
    out = []
    for k, s in enumerate(successes):
        h = {"epoch": k + 1, "success_rate": s, "distance": 0.01, "wall_s": 10.0 * (k + 1)}
        if counters:
            h.update(reward_computations=600 * (k + 1), rollout_rewards=600 * (k + 1), relabel_rewards=0)
        out.append(h)
    return out


def _result(*runs, planned=None):
    rs = [{"seed": seed, "epochs_done": len(h), "epochs_planned": planned or len(h), "history": h}
          for seed, h in runs]
    return {"runs": rs, "partial": any(r["epochs_done"] < r["epochs_planned"] for r in rs)}


def test_seed_rows_give_each_seed_and_the_mean_beside_the_thesis():
    res = _result((0, _hist([0.5, 0.95, 1.0])), (1, _hist([0.1, 0.3])), (2, _hist([0.9, 0.8, 0.9, 0.9])))
    rows = plots.seed_rows({"FetchPush": {"her": res}})
    assert [r["seed"] for r in rows] == ["0", "1", "2", "mean of 3"]
    assert [r["first ≥ 0.9"] for r in rows[:3]] == [2, "never", 1]
    assert [r["final success"] for r in rows[:3]] == [1.0, 0.3, 0.9]
    mean = rows[-1]
    assert mean["first ≥ 0.9"] == "1.5 (2 of 3)"  # over the seeds that reached 0.9
    assert mean["epochs"] == "at 2" and mean["final success"] == pytest.approx((0.95 + 0.3 + 0.8) / 3)
    assert (mean["thesis first ≥ 0.9"], mean["thesis final"]) == (14, 0.975)  # THESIS_LOGS
    never = plots.seed_rows({"FetchPickAndPlace": {"her": _result((0, _hist([0.2])))}})[-1]
    assert (never["first ≥ 0.9"], never["thesis first ≥ 0.9"], never["thesis final"]) == ("never", "never", "max 0.8")
    unknown = plots.seed_rows({"HandReach": {"fwrl": _result((0, _hist([0.2])))}})[-1]
    assert (unknown["thesis first ≥ 0.9"], unknown["thesis final"]) == ("n/a", "n/a")


def test_thesis_logs_quote_their_own_numbers():
    for (task, method), e in plots.THESIS_LOGS.items():
        for k in ("first_0p9", "final", "best"):
            if e.get(k) is not None:
                assert f"{e[k]:g}".lstrip("0") in e["text"], (task, method, k)


def test_partial_runs_are_flagged_from_the_files():
    full = _result(*[(s, _hist([0.5] * 50)) for s in range(3)])
    short = _result((0, _hist([0.5] * 50)), (1, _hist([0.5] * 12)), planned=50)
    results = {"FetchPush": {"her": full, "ours": short}}
    assert plots.is_thesis_scale(full) and not plots.is_thesis_scale(short)
    assert not plots.is_thesis_scale(_result(*[(s, _hist([0.5] * 50)) for s in range(2)]))  # 2 seeds
    rows = plots.scale_rows(results)
    assert [(r["method"], r["partial"], r["unfinished"]) for r in rows] == [("her", "no", "no"), ("ours", "yes", "yes")]
    assert rows[1]["seeds"] == "0, 1" and rows[1]["epochs done"] == "50, 12"
    assert plots.partial_sentence(results) == ("1 of 2 results files are below the thesis' scale of 3 seeds × 50 "
                                               "epochs: FetchPush ours (2 seeds, 12–50 epochs).")
    assert plots.partial_sentence({"FetchPush": {"her": full}}).startswith("Every run shown")


def test_a_file_without_reward_counters_is_reported_not_filled_in():
    h = _hist([0.1, 0.2, 0.3])
    del h[1]["relabel_rewards"]
    res = _result((0, h), (1, _hist([0.1], counters=False)))
    assert plots.reward_count_coverage(res) == (2, 4)
    (row,) = plots.scale_rows({"FetchReach": {"her": res}})
    assert row["reward counts per epoch"] == "missing in 2 of 4 epochs"


def test_every_committed_result_has_the_reward_counters_of_every_epoch():
    for path in sorted((REPO / "book" / "results" / "gcrl").glob("*_w[0-9].json")):
        have, n = plots.reward_count_coverage(json.loads(path.read_text()))
        assert n > 0 and have == n, path.name


def test_task_sentence_reads_thesis_log_entries():
    res = {"her": _result((0, _hist([0.5, 0.95])))}
    s = plots.task_sentence("FetchPush", res, plots.THESIS_LOGS)
    assert "(thesis, 50 epochs: 0.9 at 14, final 0.975)" in s


# ------------------------------------------------------------------------------------- collect
def _fake_run(root, seed, n_epochs, planned=50, task="FetchPush", method="ours"):
    name = protocols.run_name(task, method, 0.01, 6, seed)
    d = Path(root) / name
    d.mkdir(parents=True)
    cfg = {"task": task, "method": method, "distance_threshold": 0.01, "emulated_workers": 6, "world_size": 2,
           "seed": seed}
    (d / "progress.json").write_text(json.dumps({"config": cfg, "history": _hist([0.5] * n_epochs)}))
    (d / "config.json").write_text(json.dumps({**cfg, "n_epochs": planned}))
    (d / "commands.txt").write_text(f"train seed {seed}\n")
    return cfg


def test_collect_keeps_a_longer_committed_seed_until_the_rerun_passes_it(tmp_path):
    _fake_run(tmp_path / "old", 0, 20)
    _fake_run(tmp_path / "old", 1, 8)
    (path,) = protocols.collect(tmp_path / "old", tmp_path / "out")
    _fake_run(tmp_path / "new", 0, 3)  # seed 0 restarted elsewhere, seed 1 not yet
    protocols.collect(tmp_path / "new", tmp_path / "out")
    data = json.loads(path.read_text())
    prov = json.loads(path.with_name(path.name + ".provenance.json").read_text())
    assert [(r["seed"], r["epochs_done"]) for r in data["runs"]] == [(0, 20), (1, 8)]
    assert prov["kept_from_previous"] == {"0": 20, "1": 8}
    assert prov["epochs_done"] == {"0": 20, "1": 8} and len(prov["training_commands"]) == 2
    _fake_run(tmp_path / "newer", 0, 25)
    protocols.collect(tmp_path / "newer", tmp_path / "out")
    data = json.loads(path.read_text())
    assert [(r["seed"], r["epochs_done"]) for r in data["runs"]] == [(0, 25), (1, 8)]
    protocols.collect(tmp_path / "new", tmp_path / "out", replace=True)
    assert [(r["seed"], r["epochs_done"]) for r in json.loads(path.read_text())["runs"]] == [(0, 3)]


# --------------------------------------------------------------------------------------- queue
def test_thesis_queue_is_seed_by_seed_and_reports_what_is_left(tmp_path):
    runs = protocols.queue_runs("thesis")
    assert len(runs) == 12 and {r["n_epochs"] for r in runs} == {50}
    assert [r["seed"] for r in runs] == [0] * 4 + [1] * 4 + [2] * 4
    assert {(r["task"], r["method"]) for r in runs} == {(t, m) for t in ("FetchPush", "FetchPickAndPlace")
                                                         for m in ("her", "ours")}
    with pytest.raises(ValueError, match="queue must be one of"):
        protocols.queue_runs("everything")
    _fake_run(tmp_path / "runs", 0, 7, method="her")
    _fake_run(tmp_path / "committed", 0, 21, method="her")
    protocols.collect(tmp_path / "committed", tmp_path / "results")
    first = protocols.queue_status(tmp_path / "runs", tmp_path / "results")[0]
    assert (first["task"], first["method"], first["seed"]) == ("FetchPush", "her", 0)
    assert (first["epochs in run folder"], first["epochs in results"], first["epochs to train"]) == (7, 21, 43)
    other = protocols.queue_status(tmp_path / "runs", tmp_path / "results")[1]
    assert (other["epochs in run folder"], other["epochs to train"]) == (None, 50)


def test_queue_option_trains_every_unfinished_run_of_the_queue(tmp_path, monkeypatch):
    from navlit.experiments.__main__ import main
    from navlit.gcrl import her_ddpg

    seen = []
    monkeypatch.setattr(her_ddpg, "train", lambda cfg, run_dir, **kw: seen.append((cfg, kw["workers"])) or [])
    _fake_run(tmp_path / "runs", 0, 50, method="her")  # finished: skipped
    main(["gcrl", "--full", "--queue", "thesis", "--run-root", str(tmp_path / "runs"), "--out", str(tmp_path / "o"),
          "--no-progress"])
    assert len(seen) == 11
    cfg, workers = seen[0]
    assert (cfg.task, cfg.method, cfg.seed, cfg.n_epochs, workers) == ("FetchPush", "ours", 0, 50, 2)
    assert (cfg.emulated_workers, cfg.n_envs, cfg.batch_size) == (6, 6, 768)
    assert [(c.task, c.method, c.seed) for c, _ in seen][-1] == ("FetchPickAndPlace", "ours", 2)


def test_torchrun_variables_make_the_job_the_workers(monkeypatch):
    from navlit.experiments import gcrl as exp

    for k in ("RANK", "WORLD_SIZE", "LOCAL_RANK"):
        monkeypatch.delenv(k, raising=False)
    assert exp.torchrun_rank() is None
    monkeypatch.setenv("RANK", "3")
    monkeypatch.setenv("WORLD_SIZE", "6")
    monkeypatch.setenv("LOCAL_RANK", "0")
    assert exp.torchrun_rank() == (3, 6)


def test_torchrun_job_trains_one_run_on_its_processes(tmp_path):
    torchrun = Path(sys.executable).with_name("torchrun")
    if not torchrun.exists():
        pytest.skip("no torchrun beside this python")
    cmd = [str(torchrun), "--standalone", "--nproc-per-node", "2", "-m", "navlit.experiments", "gcrl",
           "--task", "FetchReach", "--epochs", "1", "--n-cycles", "1", "--n-batches", "2", "--batch-size", "8",
           "--n-test-rollouts", "1", "--hidden", "16", "--layers", "1", "--buffer-size", "500",
           "--run-root", str(tmp_path / "runs"), "--out", str(tmp_path / "out"), "--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    p = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    run_dir = tmp_path / "runs" / protocols.run_name("FetchReach", "ours", 0.01, 2, 0)
    prog = json.loads((run_dir / "progress.json").read_text())
    assert prog["config"]["world_size"] == 2 and prog["history"][-1]["epoch"] == 1
    assert prog["history"][-1]["env_steps"] == 2 * 1 * 2 * 50  # 2 processes x 1 cycle x 2 envs x T
    assert (run_dir / "rank1" / "ckpt_e0001.pt").exists()
    assert "torchrun (2 processes)" in (run_dir / "commands.txt").read_text()
    assert (tmp_path / "out" / "FetchReach_ours_1cm_w2.json").exists()


# ------------------------------------------------------------------------------------- scaling
def test_scaling_times_each_task_and_process_count():
    (row,) = protocols.scaling(("FetchReach",), (1,), emulate=1, n_cycles=1, n_batches=2, n_test_rollouts=1,
                               hidden=16, layers=1)
    assert (row["task"], row["processes"], row["n_envs_per_process"], row["batch_per_process"]) == \
        ("FetchReach", 1, 2, 256)
    assert row["env_steps"] == 1 * 2 * 50 and row["updates"] == 2 and row["full_epoch_cycles"] == 10
    assert row["cpu_s"] > 0 and row["wall_s"] >= row["epoch_wall_s"] > 0
    assert row["cpu_s_per_process"] == [row["cpu_s"]]
    with pytest.raises(ValueError, match="multiple of processes"):
        protocols.scaling(("FetchReach",), (1, 4), emulate=6)
    with pytest.raises(ValueError, match="tasks must be"):
        protocols.scaling("FetchReach")
    with pytest.raises(ValueError, match="processes must be"):
        protocols.scaling(("FetchReach",), (0,))
    with pytest.raises(ValueError, match="n_cycles"):
        protocols.scaling(("FetchReach",), (1,), n_cycles=0)


def test_committed_scaling_file_has_both_process_counts():
    path = REPO / "book" / "results" / "gcrl" / "scaling.json"
    if not path.exists():
        pytest.skip("scaling.json not measured yet")
    scaling = json.loads(path.read_text())
    rows = scaling["rows"]
    assert all(np.isfinite(r["cpu_s"]) and r["cpu_s"] > 0 for r in rows)
    for task in {r["task"] for r in rows}:
        got = {r["processes"]: r for r in rows if r["task"] == task and r["n_cycles"] == 10}
        assert {1, 2} <= set(got)
        assert got[1]["env_steps"] == got[2]["env_steps"] and got[1]["updates"] == got[2]["updates"] > 0
        summary = plots.scaling_summary(scaling, task)
        assert summary["cpu_ratio"] == pytest.approx(got[2]["cpu_s"] / got[1]["cpu_s"])
        assert summary["epoch_cpu_s"] > 0


def test_scaling_summary_compares_process_counts_at_the_same_length():
    def row(p, cycles, cpu, wall):
        return {"task": "FetchPush", "processes": p, "n_epochs": 1, "n_cycles": cycles, "full_epoch_cycles": 50,
                "cpu_s": cpu, "wall_s": wall}

    sc = {"rows": [row(1, 10, 50.0, 60.0), row(2, 10, 60.0, 40.0)]}
    s = plots.scaling_summary(sc, "FetchPush")
    assert (s["cpu_ratio"], s["speedup"], s["cpu_per_cycle_1"], s["cpu_per_cycle_2"]) == (1.2, 1.5, 5.0, 6.0)
    assert (s["epoch_cpu_cycles"], s["epoch_cpu_s"]) == (10, 300.0)
    sc["rows"].append(row(2, 30, 210.0, 90.0))  # a longer 2-process run sets the epoch's rate
    s = plots.scaling_summary(sc, "FetchPush")
    assert s["cpu_ratio"] == 1.2 and s["cpu_per_cycle_by_length"] == {10: 6.0, 30: 7.0}
    assert (s["epoch_cpu_cycles"], s["epoch_cpu_s"]) == (30, 350.0)
    with pytest.raises(ValueError, match="no 1- and 2-process rows"):
        plots.scaling_summary(sc, "FetchReach")


def test_bench_time_and_epochs_vs_her_read_the_bench():
    bench = {"her_s_to_0p9": 62.0, "ours_s_to_0p9": 93.0, "her_s_to_0p9_seed1": 112.0,
             "ours_s_to_0p9_seed1": 111.5, "her_s_to_0p9_seed2": None, "ours_s_to_0p9_seed2": 80.0,
             "rows": [{"metric": "her_s_to_0p9", "epochs": 5}, {"metric": "ours_s_to_0p9", "epochs": 6},
                      {"metric": "her_s_to_0p9_seed1", "epochs": 6}, {"metric": "ours_s_to_0p9_seed1", "epochs": 6}]}
    assert plots.bench_time_vs_her(bench) == "50% longer (93 s against 62 s)"
    assert plots.bench_time_vs_her(bench, "_seed1") == "about as long (112 s against 112 s)"
    assert plots.bench_time_vs_her(bench, "_seed2") == "not comparable (a run did not reach 0.9)"
    assert plots.bench_epochs_vs_her(bench) == "HER 5, ours 6"
    assert plots.bench_epochs_vs_her(bench, "_seed1") == "both 6"
