"""Map accuracy against ground truth (the thesis shows pictures only; we also count).

All scores are over the *observed* cells (touched by at least one ray): nothing can be said about
the others. ``accuracy`` is the fraction of observed cells labelled right; ``f1`` is the F1 score
of the occupied class (walls are few, so accuracy alone rewards an empty map); ``auc`` is the
area under the ROC curve of a marginal map P(x_i = 1) (the Mann–Whitney statistic, ties counted
one half).
"""

from __future__ import annotations

import numpy as np
from scipy.stats import rankdata

__all__ = ["map_scores", "occupancy_auc"]


def _check(truth, est, observed):
    truth, est, observed = np.asarray(truth), np.asarray(est), np.asarray(observed)
    if not (truth.shape == est.shape == observed.shape):
        raise ValueError(f"truth, estimate and observed must have one shape, got {truth.shape}, {est.shape}, "
                         f"{observed.shape}")
    if observed.dtype != bool or not observed.any():
        raise ValueError("observed must be a bool map with at least one observed cell")
    return truth.astype(bool), est, observed


def occupancy_auc(truth, marginals, observed) -> float:
    """ROC AUC of ``marginals`` for the occupied cells of ``truth`` among ``observed`` cells."""
    truth, p, observed = _check(truth, marginals, observed)
    t, s = truth[observed], np.asarray(p, float)[observed]
    if not np.isfinite(s).all():
        raise ValueError("marginals must be finite")
    n1, n0 = int(t.sum()), int((~t).sum())
    if n1 == 0 or n0 == 0:
        return float("nan")
    r = rankdata(s)
    return float((r[t].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def map_scores(truth, x, observed, marginals=None) -> dict:
    """Accuracy, precision, recall, F1 (occupied class) and, with ``marginals``, AUC."""
    truth, x, observed = _check(truth, x, observed)
    t, e = truth[observed], np.asarray(x, bool)[observed]
    tp = int(np.sum(t & e))
    fp = int(np.sum(~t & e))
    fn = int(np.sum(t & ~e))
    prec = tp / (tp + fp) if tp + fp else 0.0
    rec = tp / (tp + fn) if tp + fn else 0.0
    out = {"accuracy": float(np.mean(t == e)), "precision": prec, "recall": rec,
           "f1": 2 * prec * rec / (prec + rec) if prec + rec else 0.0, "observed_cells": int(observed.sum()),
           "occupied_cells": int(t.sum())}
    out["auc"] = occupancy_auc(truth, marginals, observed) if marginals is not None else None
    return out
