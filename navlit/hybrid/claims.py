"""The thesis' conclusions (Chapter 7) checked one by one against what the book measured.

Chapter 7 sums the thesis up: structure modelled explicitly — forward sensor models (Chapter 2),
mutual observations (Chapter 3), occlusion (Chapter 4) — gives better mapping and localization;
DRL navigation (Chapter 5) does not learn to map novel environments, and can be improved
(Chapter 6); a hierarchical hybrid of classical mapping and planning above a learned controller
(Fig 7.1) is proposed. Each :class:`Claim` below is one such statement (or a chapter result it
rests on, or one of the targets of navlit's own hybrid), with the thesis' number, the result
files that measure it and its verdict rule written in code. :func:`claims_table` reads the
committed results of every chapter (:func:`navlit.results.read_result`) and returns one row per
claim; a missing file gives the verdict ``"not measured"``, never an error.

Verdicts: ``"reproduced"``, ``"partly"``, ``"not reproduced"`` for the thesis' claims, ``"met"`` /
``"not met"`` for the hybrid's targets (the thesis only proposes the hybrid), ``"not measured"``
where a file or a number is missing.

Used in Chapter 7 (book/hybrid/index).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Claim", "CLAIMS", "VERDICTS", "NotMeasured", "claims_table", "check_claim", "verdict_summary",
           "loader", "all_or_some", "compare", "graded", "agent_rows", "pick_row", "nava3c_row",
           "hybrid_targets", "TARGETS"]

REPRODUCED, PARTLY, NOT_REPRODUCED = "reproduced", "partly", "not reproduced"
MET, NOT_MET, NOT_MEASURED = "met", "not met", "not measured"
#: every verdict a row can have
VERDICTS = (REPRODUCED, PARTLY, NOT_REPRODUCED, MET, NOT_MET, NOT_MEASURED)
#: the hybrid's targets (issue 14): (metric, eval set, comparison, threshold)
TARGETS = (("latency_1_gt_1", "unseen", ">", 1.0), ("distance_inefficiency", "unseen", "<=", 1.2),
           ("shortest_path_choice", "planning", ">=", 0.9))
TRAIN_CONDITION = {"apples": True, "random_textures": True}


class NotMeasured(Exception):
    """A claim's numbers are not in the result files (a run not made, or a row missing)."""


# ------------------------------------------------------------------------------ verdict rules
def compare(value, op: str, threshold: float, yes: str = REPRODUCED, no: str = NOT_REPRODUCED) -> str:
    """``yes`` if ``value op threshold`` holds (op one of ``>``, ``>=``, ``<``, ``<=``), else ``no``;
    ``"not measured"`` for a missing or non-finite value.

    >>> compare(2.1, ">", 1.0, "met", "not met")
    'met'
    """
    ops = {">": float.__gt__, ">=": float.__ge__, "<": float.__lt__, "<=": float.__le__}
    if op not in ops:
        raise ValueError(f"op must be one of {sorted(ops)}, got {op!r}")
    if value is None or not math.isfinite(float(value)):
        return NOT_MEASURED
    return yes if ops[op](float(value), float(threshold)) else no


def all_or_some(flags) -> str:
    """``"reproduced"`` if every flag is true, ``"partly"`` if some are, ``"not reproduced"`` if
    none; ``"not measured"`` when there are none (None flags are left out).

    >>> all_or_some([True, False])
    'partly'
    """
    flags = [bool(f) for f in flags if f is not None]
    if not flags:
        return NOT_MEASURED
    return REPRODUCED if all(flags) else PARTLY if any(flags) else NOT_REPRODUCED


def graded(value, full: float, some: float) -> str:
    """``"reproduced"`` if ``value >= full``, ``"partly"`` if ``value > some``, else ``"not
    reproduced"`` (e.g. an error ratio: ten-fold, better at all, not better).

    >>> graded(35.6, 10, 1)
    'reproduced'
    """
    if value is None or not math.isfinite(float(value)):
        return NOT_MEASURED
    return REPRODUCED if value >= full else PARTLY if value > some else NOT_REPRODUCED


# ------------------------------------------------------------------------------ result access
def loader(results=None) -> Callable[[str, str], dict]:
    """A function ``load(chapter, name) -> data`` that raises FileNotFoundError when missing.

    Parameters
    ----------
    results : None (the committed files, through :func:`navlit.results.read_result`), a folder
        holding ``<chapter>/<name>`` JSON files, or a mapping ``{(chapter, name): data}``.

    Returns
    -------
    the load function.
    """
    if results is None:
        from ..results import read_result

        return lambda chapter, name: read_result(chapter, name)[0]
    if isinstance(results, Mapping):
        def load(chapter, name):
            try:
                return results[(chapter, name)]
            except KeyError:
                raise FileNotFoundError(f"{chapter}/{name}") from None
        return load
    if isinstance(results, (str, Path)):
        root = Path(results)

        def load(chapter, name):
            path = root / chapter / name
            if not path.is_file():
                raise FileNotFoundError(str(path))
            return json.loads(path.read_text())
        return load
    raise TypeError(f"results must be None, a folder or a mapping, got {type(results).__name__}")


def _cond(row) -> bool:
    c = row.get("condition") or {}
    return all(bool(c.get(k, True)) == v for k, v in TRAIN_CONDITION.items())


def pick_row(rows, agent: str, *, planning_map: str | None = None, stage: int | None = None,
             eval_set: str | None = None) -> dict:
    """The row of ``agent`` under the training condition (apples, random textures), optionally on
    one planning map, stage or evaluation set; raises :class:`NotMeasured` when there is none."""
    for r in rows:
        if (r.get("agent") == agent and _cond(r) and (planning_map is None or r.get("planning_map") == planning_map)
                and (stage is None or r.get("stage") == stage) and (eval_set is None or r.get("eval_set") == eval_set)):
            return r
    raise NotMeasured(f"no {agent} row" + (f" on {planning_map}" if planning_map else "")
                      + (f" at stage {stage}" if stage else ""))


def nava3c_row(rows, *, planning_map: str | None = None) -> dict:
    """Chapter 5's trained NavA3C+D1D2L row with the most training maps (training condition)."""
    cand = [r for r in rows if r.get("kind") == "trained" and _cond(r)
            and (planning_map is None or r.get("planning_map") == planning_map)]
    if not cand:
        raise NotMeasured("no trained NavA3C+D1D2L row")
    return max(cand, key=lambda r: (r.get("n_train_maps") or 0, r.get("env_steps") or 0))


def agent_rows(eval_set: str, results=None) -> list[dict]:
    """The rows of the Chapter 7 table on ``"unseen"`` or ``"planning"`` maps: every row of
    ``hybrid/<eval_set>.json`` (whatever agents it holds, in its order) and, when that file has no
    trained NavA3C row, Chapter 5's (:func:`nava3c_row` of ``nav/<eval_set>.json``). Missing
    files give no rows."""
    if eval_set not in ("unseen", "planning"):
        raise ValueError(f"eval_set must be 'unseen' or 'planning', got {eval_set!r}")
    load = loader(results)
    out = []
    try:
        out = [r for r in load("hybrid", f"{eval_set}.json")["rows"] if _cond(r)]
    except FileNotFoundError:
        pass
    if not any(r.get("kind") == "trained" for r in out):
        try:
            nav = load("nav", f"{eval_set}.json")["rows"]
            if eval_set == "planning":
                maps = list(dict.fromkeys(r.get("planning_map") for r in nav if r.get("kind") == "trained"))
                extra = [nava3c_row(nav, planning_map=m) for m in maps]
            else:
                extra = [nava3c_row(nav)]
            out += extra
        except (FileNotFoundError, NotMeasured):
            pass
    return out


def _mean(row, key):
    v = (row.get("mean") or {}).get(key)
    if v is None or not math.isfinite(float(v)):
        raise NotMeasured(f"{row.get('agent')}: no {key}")
    return float(v)


def _two_se(row, key) -> float:
    s = float((row.get("std") or {}).get(key) or 0.0)
    n = int((row.get("n") or {}).get(key) or 0)
    return 2.0 * s / math.sqrt(n) if n > 0 else math.inf


def _exploits(agent, wall, oracle):
    from ..nav.plots import exploitation_verdict

    v = exploitation_verdict(agent, wall, oracle)
    return v


def _planning_mean(rows, agent: str | None) -> tuple[float, dict]:
    """Mean shortest-path choice over the planning maps of ``agent`` (None: trained NavA3C)."""
    maps = list(dict.fromkeys(r.get("planning_map") for r in rows if r.get("planning_map")))
    per = {}
    for m in maps:
        try:
            r = nava3c_row(rows, planning_map=m) if agent is None else pick_row(rows, agent, planning_map=m)
        except NotMeasured:
            continue
        v = (r.get("mean") or {}).get("shortest_path_choice")
        if v is not None:
            per[m] = float(v)
    if not per:
        raise NotMeasured(f"no shortest-path choice for {agent or 'NavA3C+D1D2L'}")
    return sum(per.values()) / len(per), per


# ------------------------------------------------------------------------------- the claims
@dataclass(frozen=True)
class Claim:
    """One checked statement.

    Parameters
    ----------
    key : short identifier.
    chapter : the thesis chapter whose result it is (2-7).
    section : where the thesis says it ("§2.7", "conclusion" for Chapter 7's text, "target" for
        the hybrid's targets).
    claim : the statement, quoted or paraphrased.
    thesis : the thesis' number (or "qualitative").
    rule : the verdict rule in words (the code is ``measure``).
    files : the result files it reads, ``"<chapter>/<name>"``.
    measure : ``measure(files) -> (value, navlit text, verdict)`` with ``files`` the loaded data by
        name; raises :class:`NotMeasured` when a number is missing.
    """
    key: str
    chapter: int
    section: str
    claim: str
    thesis: str
    rule: str
    files: tuple[str, ...]
    measure: Callable[[dict], tuple]


# --- Chapter 2 --------------------------------------------------------------------------------
def _bp_keys(d):
    return [k for k in d if k.startswith(("bp_sum_", "bp_max_")) and not k.endswith("_gsm")]


def _m_faster(files):
    ds = files["mapping/summary.json"]["datasets"]
    bp, dd = {}, {}
    for name, d in ds.items():
        sp = [d["speedup_over_mh_heat"][k] for k in _bp_keys(d["speedup_over_mh_heat"])]
        bp[name] = max((s for s in sp if s is not None), default=None)
        dd[name] = d["reach"].get("dd") is not None
    if not bp:
        raise NotMeasured("no dataset")
    bp_all = all(v is not None and v > 1.0 for v in bp.values())
    verdict = (REPRODUCED if bp_all and all(dd.values()) else PARTLY if bp_all or any(dd.values())
               else NOT_REPRODUCED)
    lo = min(v for v in bp.values() if v is not None) if any(v is not None for v in bp.values()) else None
    n_bp = sum(v is not None and v > 1 for v in bp.values())
    text = ((f"fastest BP reaches MH's 100-CPU-s energy {lo:.0f}x or more sooner than MH on " if lo is not None
             else "no BP schedule reaches MH's 100-CPU-s energy sooner than MH on ")
            + f"{n_bp}/{len(bp)} datasets; the thesis' DD (Alg 2) reaches it on {sum(dd.values())}/{len(dd)}")
    return lo, text, verdict


def _m_dd_vs_bp(files):
    ds = files["mapping/summary.json"]["datasets"]
    wins, wins_ls = [], []
    for d in ds.values():
        e = d["best_energy"]
        bp = min(e[k] for k in _bp_keys(e) if e[k] is not None)
        wins.append(e["dd"] < bp)
        wins_ls.append(e.get("dd_ls") is not None and e["dd_ls"] < bp)
    if not wins:
        raise NotMeasured("no dataset")
    n = sum(wins)
    verdict = REPRODUCED if n > len(wins) / 2 else NOT_REPRODUCED
    text = (f"the thesis' DD ends below the best BP energy on {n}/{len(wins)} datasets "
            f"(DD with ICM decoding: {sum(wins_ls)}/{len(wins)})")
    return float(n), text, verdict


def _m_accuracy(files):
    ds = files["mapping/summary.json"]["datasets"]
    bp_better, dd_better, parts = [], [], []
    scored = {name: d["scores"] for name, d in ds.items() if (d.get("scores") or {}).get("inverse")}
    for name, s in scored.items():  # a real log (Intel) has no ground truth
        inv = s["inverse"]["f1"]
        bp_better.append(s["bp_sum_random"]["f1"] > inv)
        dd_better.append(s["dd"]["f1"] > inv)
        parts.append(f"{name}: DD {s['dd']['f1']:.3f}, BP {s['bp_sum_random']['f1']:.3f}, inverse {inv:.3f}")
    if not parts:
        raise NotMeasured("no dataset with ground truth")
    verdict = all_or_some(bp_better + dd_better)
    gain = min(s["dd"]["f1"] - s["inverse"]["f1"] for s in scored.values())
    return gain, "F1 of the walls, " + "; ".join(parts), verdict


# --- Chapter 3 --------------------------------------------------------------------------------
def _m_tenfold(files):
    loc = files["mutloc/grid.json"]["summary"]["localization"]
    ours, aruco = loc["mutual_refined"]["median_trans_m"], loc["aruco"]["median_trans_m"]
    if not ours or aruco is None:
        raise NotMeasured("no median translation error")
    ratio = aruco / ours
    return ratio, (f"median translation error {100 * ours:.2f} cm (ours) against {100 * aruco:.1f} cm "
                   f"(one-sided ArUco, for ARToolKit): {ratio:.0f}x"), graded(ratio, 10.0, 1.0)


def _m_recon(files):
    rec = files["mutloc/grid.json"]["summary"]["reconstruction"]
    ours = rec["mutual_refined"]["mean_nn_m"]
    sfm = {k: rec[k]["mean_nn_m"] for k in ("sfm_oracle", "sfm") if k in rec and rec[k]["mean_nn_m"] is not None}
    if ours is None or not sfm:
        raise NotMeasured("no reconstruction distances")
    verdict = all_or_some([ours < v for v in sfm.values()])
    text = (f"mean distance to the surface {ours:.4f} m (ours) against "
            + ", ".join(f"{v:.4f} m ({k.replace('_', ' ')})" for k, v in sfm.items()))
    return ours, text, verdict


# --- Chapter 4 --------------------------------------------------------------------------------
_ASSOC_BASELINES = ("BBox", "BM", "RAS")


def _assoc_best(tab) -> list[bool]:
    best = []
    for s in tab["Ours"]["hard"]:
        base = [tab[b]["hard"][s] for b in _ASSOC_BASELINES if tab[b]["hard"][s] is not None]
        if tab["Ours"]["hard"][s] is not None and base:
            best.append(tab["Ours"]["hard"][s] < min(base))
    return best


def _m_assoc(files):
    """Both settings of the given 3D cars: navlit's accurate ones and the detector-level ones (the
    thesis' own given cars, Table 4.3's initialisation error)."""
    tab = files["occlusion/association.json"]["table"]
    det = files["occlusion/association_detector.json"]["table"]
    best, best_det = _assoc_best(tab), _assoc_best(det)
    ours, bbox = tab["Ours"]["hard"]["All"], tab["BBox"]["hard"]["All"]
    ours_d, bbox_d = det["Ours"]["hard"]["All"], det["BBox"]["hard"]["All"]
    text = (f"accurate given cars: ours lowest on {sum(best)}/{len(best)} subsets, all points "
            f"{100 * ours:.1f} % against {100 * bbox:.1f} % (BBox); detector-level given cars: lowest on "
            f"{sum(best_det)}/{len(best_det)}, {100 * ours_d:.1f} % against {100 * bbox_d:.1f} %")
    return 100 * ours, text, all_or_some(best + best_det)


def _m_loc_occ(files):
    tab = files["occlusion/localization.json"]["table"]
    occ, no = tab["track+detect"]["t"], tab["trackNoOcc+detectNoOcc"]["t"]
    return occ, (f"translation error {occ:.2f} m with the occlusion model against {no:.2f} m without"), \
        compare(occ, "<", no)


_COMBOS = ("trackNoOcc+detectNoOcc", "trackNoOcc+detect", "track+detectNoOcc", "track+detect")


def _m_loc_init(files):
    tab = files["occlusion/localization.json"]["table"]
    init = tab["Initialization"]
    t_ok = [tab[c]["t"] < init["t"] for c in _COMBOS]
    d_ok = [tab[c]["dim"] < init["dim"] for c in _COMBOS]
    verdict = REPRODUCED if all(t_ok) and all(d_ok) else PARTLY if any(t_ok) or any(d_ok) else NOT_REPRODUCED
    text = (f"below the initialisation ({init['t']:.2f} m, {init['dim']:.2f} m) in translation for "
            f"{sum(t_ok)}/4 and in dimensions for {sum(d_ok)}/4 energy combinations")
    return float(sum(t_ok) + sum(d_ok)), text, verdict


# --- Chapter 5 --------------------------------------------------------------------------------
def _steps(row) -> str:
    """", N env steps" of a trained row (the thesis trained up to 1e8), or nothing."""
    n = row.get("env_steps")
    return f", {n:,} env steps" if n else ""


def _exploit_text(v, who):
    return (f"{who}: Latency 1:>1 {v['latency']:.2f} (wall follower {v['latency_wall']:.2f}, "
            f"{v['latency_margin']:+.1f} s.e.), Distance-inefficiency {v['ineff']:.2f} "
            f"(wall follower {v['ineff_wall']:.2f}, oracle {v['ineff_oracle']:.2f})")


def _m_same_map(files):
    rows = files["nav/stages.json"]["rows"]
    found = []
    for stage in (3, 4):  # random goal on a static map
        trained = [r for r in rows if r.get("kind") == "trained" and r.get("stage") == stage
                   and r.get("eval_set") == "train_map" and _cond(r)]
        for r in trained:
            try:
                wall = pick_row(rows, "wall-follower", stage=stage, eval_set="train_map")
                oracle = pick_row(rows, "oracle", stage=stage, eval_set="train_map")
            except NotMeasured:
                continue
            found.append((stage, r, _exploits(r, wall, oracle)))
    if not found:
        raise NotMeasured("no trained stage-3/4 run")
    # a run too seldom at the goal to define Latency 1:>1 (< 2 episodes with 2 hits) shows no
    # exploitation either: it counts as not exploiting
    n = sum(bool(v["exploits"]) for _, _, v in found)
    decided = [f for f in found if f[2]["decided"]]
    parts = [f"{n}/{len(found)} stage-3/4 runs exploit the map"]
    if decided:
        stage, r, v = max(decided, key=lambda f: (bool(f[2]["exploits"]), f[2]["latency_margin"] or -math.inf))
        parts.append("best: " + _exploit_text(v, f"stage {stage} ({r.get('run')}{_steps(r)})"))
    undecided = [f"stage {s} ({r.get('run')}{_steps(r)}, {_mean(r, 'goal_hits'):.1f} goal hits per episode)"
                 for s, r, v in found if not v["decided"]]
    if undecided:
        parts.append("too few goal hits to define the tests: " + ", ".join(undecided))
    value = max((_mean(r, "goal_hits") for _, r, _ in found))
    return value, "; ".join(parts), REPRODUCED if n else NOT_REPRODUCED


def _m_planning_nav(files):
    mean, per = _planning_mean(files["nav/planning.json"]["rows"], None)
    text = "NavA3C+D1D2L shortest-path choice " + " / ".join(f"{100 * v:.1f} %" for v in per.values()) \
        + f" ({', '.join(per)}), mean {100 * mean:.1f} %"
    return 100 * mean, text, compare(mean, "<", 0.75)


# --- Chapter 6 --------------------------------------------------------------------------------
def _first(history, level=0.9):
    return next((h for h in history if h["success_rate"] >= level), None)


def _m_no_goal_reward(files):
    ok, parts = [], []
    for task in ("FetchReach", "FetchPush"):
        runs = files[f"gcrl/{task}_ours_1cm_w6.json"]["runs"]
        best = max((h["success_rate"] for r in runs for h in r["history"]), default=None)
        if best is None:
            continue
        ok.append(best >= 0.9)
        hits = [_first(r["history"]) for r in runs]
        first = min((h["epoch"] for h in hits if h), default=None)
        parts.append(f"{task}: best success {best:.2f}" + (f", 0.9 first at epoch {first}" if first else ""))
    if not ok:
        raise NotMeasured("no training history")
    return float(sum(ok)), "ours (no goal reward): " + "; ".join(parts), all_or_some(ok)


def _m_reward_count(files):
    ok, ratios, parts = [], [], []
    for task in ("FetchReach", "FetchPush"):
        first = {}
        for m in ("her", "ours"):
            hits = [_first(r["history"]) for r in files[f"gcrl/{task}_{m}_1cm_w6.json"]["runs"]]
            first[m] = min((h["reward_computations"] for h in hits if h), default=None)
        if first["her"] and first["ours"]:
            ratios.append(first["her"] / first["ours"])
            ok.append(ratios[-1] > 1)
            parts.append(f"{task} {ratios[-1]:.0f}x")
        elif first["her"] or first["ours"]:  # only one of them got there: it needed fewer
            ok.append(first["ours"] is not None)
            parts.append(f"{task}: only {'ours' if first['ours'] else 'HER'} reached 0.9")
    if not ok:
        raise NotMeasured("neither method reached 0.9 success on either task")
    return (min(ratios) if ratios else float(sum(ok))), \
        ("HER's reward computations at its first 0.9 success over ours at ours: " + ", ".join(parts)), \
        all_or_some(ok)


# --- Chapter 7 --------------------------------------------------------------------------------
def _refs(rows):
    return pick_row(rows, "wall-follower"), pick_row(rows, "oracle")


def _m_drl_no_map(files):
    rows = files["nav/unseen.json"]["rows"]
    agent = nava3c_row(rows)
    v = _exploits(agent, *_refs(rows))
    if not v["decided"]:
        raise NotMeasured("fewer than two episodes with two goal hits")
    who = f"NavA3C+D1D2L on {agent.get('n_train_maps')} maps ({agent.get('run')}{_steps(agent)})"
    return v["latency"], _exploit_text(v, who), NOT_REPRODUCED if v["exploits"] else REPRODUCED


def _m_hybrid_maps(files):
    rows = files["hybrid/unseen.json"]["rows"]
    v = _exploits(pick_row(rows, "hybrid"), *_refs(rows))
    nav = files["nav/unseen.json"]["rows"]
    vn = _exploits(nava3c_row(nav), *_refs(nav))
    if not (v["decided"] and vn["decided"]):
        raise NotMeasured("a test is undefined")
    ok = bool(v["exploits"]) and not vn["exploits"]
    text = (_exploit_text(v, "hybrid") + "; NavA3C+D1D2L " + ("exploits" if vn["exploits"] else "does not"))
    return v["latency"], text, REPRODUCED if ok else PARTLY if v["exploits"] else NOT_REPRODUCED


def hybrid_targets(unseen_rows, planning_rows, agent: str = "hybrid") -> list[dict]:
    """The three targets (:data:`TARGETS`) for one agent's rows: dicts with ``metric``, ``target``,
    ``value``, ``detail`` and ``met`` (True / False / None when not measured).

    Latency 1:>1 is "clearly" above 1 when its mean minus two standard errors is; Distance-
    inefficiency is the mean over the unseen maps; the shortest-path choice is the mean over the
    planning maps."""
    out = []
    for metric, eval_set, op, thr in TARGETS:
        rec = {"agent": agent, "metric": metric, "eval_set": eval_set, "target": f"{op} {thr:g}",
               "value": None, "detail": "not measured", "met": None}
        try:
            if eval_set == "unseen":
                r = pick_row(unseen_rows, agent)
                m = _mean(r, metric)
                if metric == "latency_1_gt_1":
                    se2 = _two_se(r, metric)
                    rec.update(value=m, detail=f"{m:.2f} ± {se2:.2f} (2 s.e.)", met=(m - se2) > thr)
                else:
                    rec.update(value=m, detail=f"{m:.2f}", met=compare(m, op, thr, MET, NOT_MET) == MET)
            else:
                m, per = _planning_mean(planning_rows, agent)
                rec.update(value=m, detail=f"{100 * m:.1f} % (" + " / ".join(f"{100 * v:.1f}" for v in per.values())
                           + f" % on {', '.join(per)})", met=compare(m, op, thr, MET, NOT_MET) == MET)
        except NotMeasured:
            pass
        out.append(rec)
    return out


def _target(i):
    def measure(files):
        t = hybrid_targets(files["hybrid/unseen.json"]["rows"], files["hybrid/planning.json"]["rows"])[i]
        if t["met"] is None:
            raise NotMeasured(f"no {t['metric']} of the hybrid")
        return t["value"], "hybrid: " + t["detail"], MET if t["met"] else NOT_MET
    return measure


_GC = tuple(f"gcrl/{t}_{m}_1cm_w6.json" for t in ("FetchReach", "FetchPush") for m in ("her", "ours"))

#: the claims, in the order of the thesis
CLAIMS: tuple[Claim, ...] = (
    Claim("ch2-faster", 2, "§2.7, Ch 7",
          "modern inference (BP, DD) on the forward-model factor graph \"in all cases, lead[s] to lower "
          "energies faster than our baselines\"", "qualitative (Fig 2.3, 3 datasets)",
          "reproduced if on every dataset the fastest BP schedule and the thesis' DD reach MH-with-heat-map's "
          "final energy sooner than MH does; partly if only BP (or only DD) does",
          ("mapping/summary.json",), _m_faster),
    Claim("ch2-dd-vs-bp", 2, "§2.7", "\"DD outperforms BP in typical cases\"", "qualitative (Fig 2.3)",
          "reproduced if the thesis' DD ends at a lower energy than the best BP on most datasets",
          ("mapping/summary.json",), _m_dd_vs_bp),
    Claim("ch2-accuracy", 2, "Fig 2.4, Ch 7",
          "forward sensor models give more accurate maps: BP and DD converge to thick solid walls, the "
          "inverse model's are ragged", "qualitative (Fig 2.4)",
          "reproduced if BP and DD both have a higher wall F1 than the inverse model on every simulated "
          "dataset; partly if some do",
          ("mapping/summary.json",), _m_accuracy),
    Claim("ch3-tenfold", 3, "§3.6, Table 3.2",
          "mutual localization is far more accurate than the fiducial baseline, \"a tenfold error reduction\"",
          "0.016 m vs 0.57 m (ARToolKit), 36x",
          "reproduced if the baseline's median translation error is >= 10x ours; partly if > 1x",
          ("mutloc/grid.json",), _m_tenfold),
    Claim("ch3-recon", 3, "§3.5.3, §3.6",
          "reconstruction from mutual localization is more accurate than from egomotion SfM (Bundler)",
          "0.18 m vs 0.33 m",
          "reproduced if our mean point-to-surface distance is below every SfM variant's; partly if some",
          ("mutloc/grid.json",), _m_recon),
    Claim("ch4-assoc", 4, "§4.5, Table 4.2",
          "the continuous occlusion model gives the best mean association error on every set of tracks",
          "8.6 % vs 12.6 % (BBox) on all points",
          "reproduced if ours is below BBox, BM and RAS on every subset with both the accurate and the "
          "detector-level given cars; partly if on some",
          ("occlusion/association.json", "occlusion/association_detector.json"), _m_assoc),
    Claim("ch4-translation", 4, "§4.5, Table 4.3",
          "\"the use of the continuous occlusion model improves the localization accuracy in terms of the "
          "translation error\"", "3.24 m vs 3.95 m without",
          "reproduced if track+detect has a lower mean translation error than trackNoOcc+detectNoOcc",
          ("occlusion/localization.json",), _m_loc_occ),
    Claim("ch4-init", 4, "§4.5, Table 4.3",
          "\"minimizing different combinations of energies yields lower errors than the initialization\"",
          "all 4 below 5.61 m / 3.23 m",
          "reproduced if all four combinations are below the initialisation in translation and dimension "
          "error; partly if some are, in either",
          ("occlusion/localization.json",), _m_loc_init),
    Claim("ch5-same-map", 5, "§5.6",
          "trained and tested on the same map (random goal), DRL performs \"some degree of path-planning and "
          "mapping\", inconsistently", "Latency 1:>1 > 1, large s.d. (Fig 5.4)",
          "reproduced if a stage-3/4 run passes both tests of Chapter 5's exploitation verdict (Latency 1:>1 "
          "> wall follower's by 2 s.e.; Distance-inefficiency nearer the oracle's than the wall follower's)",
          ("nav/stages.json",), _m_same_map),
    Claim("ch5-planning", 5, "§5.5.1",
          "on the Square / Wrench / Goal maps DRL takes the shortest route no more often than chance",
          "50.4 / 32.9 / 42.6 %",
          "reproduced if NavA3C+D1D2L's mean shortest-path choice over the maps is < 75 % (halfway between "
          "chance, 50 %, and always)",
          ("nav/planning.json",), _m_planning_nav),
    Claim("ch6-no-goal-reward", 6, "§6.7",
          "goal-conditioned learning \"is possible in the absence of goal reward\"",
          "0.9 success at epoch 6 (Reach), 25 (Push)",
          "reproduced if ours (path reward + step loss) reaches >= 0.9 test success on FetchReach and "
          "FetchPush; partly if on one", _GC[1::2], _m_no_goal_reward),
    Claim("ch6-reward-count", 6, "§6.5",
          "ours needs far fewer reward computations than HER for the same success", "qualitative (Fig 6.2)",
          "reproduced if, on FetchReach and FetchPush, HER's reward computations at its first 0.9 success "
          "exceed ours at ours; partly if on one", _GC, _m_reward_count),
    Claim("ch7-drl-no-map", 7, "conclusion, §5.6",
          "\"we do not have a navigation driven DRL algorithm that learns to build a map in novel "
          "environments\"", "Latency 1:>1 ≈ 1 on unseen maps (Fig 5.5)",
          "reproduced if NavA3C+D1D2L (most training maps) on the unseen maps fails Chapter 5's "
          "exploitation verdict against the wall follower and the oracle",
          ("nav/unseen.json",), _m_drl_no_map),
    Claim("ch7-hybrid", 7, "conclusion, Fig 7.1",
          "hypothesis: classical mapping and planning above the controller gives the map exploitation "
          "DRL does not learn", "proposed only",
          "reproduced if the hybrid passes the exploitation verdict on the unseen maps and NavA3C+D1D2L "
          "does not; partly if both pass",
          ("hybrid/unseen.json", "nav/unseen.json"), _m_hybrid_maps),
    Claim("ch7-target-latency", 7, "target", "the hybrid's Latency 1:>1 on unseen maps is clearly > 1",
          "NavA3C ≈ 1 (Fig 5.5)", "met if the mean minus 2 standard errors is > 1",
          ("hybrid/unseen.json", "hybrid/planning.json"), _target(0)),
    Claim("ch7-target-ineff", 7, "target", "the hybrid's Distance-inefficiency on unseen maps is <= 1.2",
          "NavA3C: large (Fig 5.4)", "met if the mean over the unseen maps is <= 1.2",
          ("hybrid/unseen.json", "hybrid/planning.json"), _target(1)),
    Claim("ch7-target-shortest", 7, "target", "the hybrid takes the shortest path on the planning maps in "
          ">= 90 % of episodes", "NavA3C 50.4 / 32.9 / 42.6 %",
          "met if the mean over the Square, Wrench and Goal maps is >= 90 %",
          ("hybrid/unseen.json", "hybrid/planning.json"), _target(2)),
)


def check_claim(claim: Claim, results=None) -> dict:
    """One row of the claims table for ``claim``.

    Parameters
    ----------
    claim : a :class:`Claim`.
    results : where the result files come from (:func:`loader`).

    Returns
    -------
    dict with ``key``, ``chapter``, ``section``, ``claim``, ``thesis``, ``navlit`` (text), ``value`` (the
    main number, None when not measured), ``verdict`` (one of :data:`VERDICTS`), ``rule``, ``files``.
    """
    if not isinstance(claim, Claim):
        raise TypeError(f"claim must be a Claim, got {type(claim).__name__}")
    load = results if callable(results) else loader(results)
    row = {"key": claim.key, "chapter": claim.chapter, "section": claim.section, "claim": claim.claim, "thesis": claim.thesis,
           "navlit": "", "value": None, "verdict": NOT_MEASURED, "rule": claim.rule, "files": list(claim.files)}
    try:
        files = {name: load(*name.split("/", 1)) for name in claim.files}
    except FileNotFoundError as exc:
        row["navlit"] = f"missing result file ({Path(str(exc.args[0]) if exc.args else '?').name})"
        return row
    try:
        value, text, verdict = claim.measure(files)
    except NotMeasured as exc:
        row["navlit"] = f"not in the results: {exc}"
        return row
    except (KeyError, IndexError, TypeError, ValueError, ZeroDivisionError) as exc:
        row["navlit"] = f"unexpected result format ({type(exc).__name__}: {exc})"
        return row
    if verdict not in VERDICTS:
        raise ValueError(f"{claim.key}: verdict {verdict!r} is not one of {VERDICTS}")
    row.update(navlit=text, value=None if value is None else float(value), verdict=verdict)
    return row


def claims_table(results=None, claims=CLAIMS) -> list[dict]:
    """Every claim checked against the result files: one row per claim (:func:`check_claim`).

    Parameters
    ----------
    results : None (the committed files), a folder of ``<chapter>/<name>`` JSON files, or a mapping
        ``{(chapter, name): data}``.
    claims : the claims to check (default :data:`CLAIMS`).

    Returns
    -------
    list of row dicts (:func:`check_claim`, with ``no.`` the row number from 1), in the order of
    ``claims``.
    """
    load = loader(results)
    return [{"no.": k + 1, **check_claim(c, load)} for k, c in enumerate(claims)]


def verdict_summary(rows) -> str:
    """A paragraph counting the verdicts of ``rows`` (from :func:`claims_table`), naming the
    claims not reproduced and the partial ones, giving Chapter 7's own rows with their numbers,
    and the targets met and missed."""
    rows = list(rows)
    if not rows:
        return "No claims were checked."
    thesis = [r for r in rows if r["section"] != "target"]
    targets = [r for r in rows if r["section"] == "target"]
    count = {v: sum(r["verdict"] == v for r in thesis) for v in VERDICTS}
    count[MET] = sum(r["verdict"] == MET for r in targets)
    count[NOT_MET] = sum(r["verdict"] == NOT_MET for r in targets)
    parts = [f"Of the thesis' {len(thesis)} claims checked here, {count[REPRODUCED]} are reproduced, "
             f"{count[PARTLY]} partly and {count[NOT_REPRODUCED]} not"
             + (f"; {count[NOT_MEASURED]} could not be measured" if count[NOT_MEASURED] else "") + "."]

    def names(v, among=thesis):
        return "; ".join(f"Ch {r['chapter']} ({r['section']}): {r['claim']}" for r in among if r["verdict"] == v)
    if count[NOT_REPRODUCED]:
        parts.append(f"Not reproduced — {names(NOT_REPRODUCED)}.")
    if count[PARTLY]:
        parts.append(f"Partly — {names(PARTLY)}.")
    ch7 = [r for r in thesis if r["chapter"] == 7]
    if ch7:
        parts.append("Chapter 7 itself: " + "; ".join(f"{r['claim']} — {r['verdict']} ({r['navlit']})"
                                                      for r in ch7) + ".")
    if targets:
        parts.append(f"The hybrid meets {count[MET]} of its {len(targets)} targets"
                     + (f"; missed: {names(NOT_MET, targets)}" if count[NOT_MET] else "") + ".")
    return " ".join(parts)
