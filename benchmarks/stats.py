"""Statistics across worlds: relative lengths, success rates, ranks, Friedman, Wilcoxon-Holm, profiles.

For a set of worlds (the generated worlds of a family) and the labels of one
stage (raw planners, their splines, or the refined seed kinds), each label
gets one *score* per world: the median over its runs there of the length,
where a run that failed (no path, or the independent check refused it; for
refined runs: not feasible) counts as +inf. So a stochastic planner that fails
on more than half of its seeds scores inf on that world; a deterministic one
has one run. Runs that ended in an exception (status ``error``: the harness,
not the planner) are not counted; a label with no counted run on a world has
no score there (NaN) and that world leaves every comparison involving it.

* **relative length**: the label's score divided by the best length any run
  of any label of the stage found on the world (1 = it found the best);
* **success**: successful runs / runs, and worlds where at least one run of
  the label succeeded;
* **ranks**: per world, the labels ranked by score (1 = best, ties share the
  mean rank, all failures tie last), averaged over the worlds where every
  label has a score and at least one succeeded; the **Friedman test**
  (``scipy.stats.friedmanchisquare``) on those ranks;
* **pairwise tests**: the Wilcoxon signed-rank test (``scipy.stats.wilcoxon``,
  two-sided, zero differences dropped) on the per-world log ratio
  ``log(score_A / score_B)`` (scale-free: a 10 km world does not outweigh a
  1 km one; a failure on one side is a difference larger than any finite one;
  worlds where both failed are left out of the pair), with Holm's correction
  over the pairs of one table;
* **performance profiles** (Dolan & Moré 2002): per world the ratio of a
  label's score to the best score of the stage there; rho(tau) = the fraction
  of worlds with ratio <= tau.

Below :data:`MIN_WORLDS` worlds the tables give the numbers but no verdict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["MIN_WORLDS", "ALPHA", "PROFILE_TAUS", "StageTable", "stage_table", "stage_labels", "summary_rows",
           "friedman", "pairwise", "holm", "profile", "pairs_that_matter", "run_ok", "family_tables"]

MIN_WORLDS = 10
ALPHA = 0.05
PROFILE_TAUS = (1.0, 1.01, 1.02, 1.05, 1.1, 1.25, 1.5, 2.0)
#: relative tolerance of "equal lengths" (ties, "found the best")
TIE_RTOL = 1e-9


def run_ok(r) -> bool:
    """A successful run: a path that the independent check found collision-free (refined: feasible)."""
    if not r.get("path_m"):
        return False
    if r.get("stage") == "refined":
        return bool(r.get("feasible"))
    return bool(r.get("collision_free"))


def _value(r) -> float:
    v = r.get("length_m")
    if not run_ok(r) or v is None or not isinstance(v, (int, float)) or not math.isfinite(v):
        return math.inf
    return float(v)


def stage_labels(records, stage: str, planners) -> list[str]:
    """The labels of ``stage`` among ``records``, in the order of ``planners`` (then the rest, sorted)."""
    from .common import STRAIGHT, label

    if stage == "raw":
        order = list(planners)
    elif stage == "spline":
        order = [label("spline", p) for p in planners]
    else:
        order = [label("refined", STRAIGHT)]
        for p in planners:
            order += [label("refined", p), label("refined", f"spline({p})")]
    present = {r["label"] for r in records if r.get("stage") == stage}
    return [lab for lab in order if lab in present] + sorted(present - set(order))


@dataclass
class StageTable:
    stage: str
    labels: list
    worlds: list         # scenario hashes, one per row
    names: list          # world names, one per row
    score: np.ndarray    # (W, L) median over runs, failed runs +inf; NaN: no counted run
    best_run: np.ndarray  # (W, L) shortest successful run (inf: none; NaN: no counted run)
    runs: np.ndarray     # (W, L) counted runs
    ok: np.ndarray       # (W, L) successful runs

    @property
    def world_best(self) -> np.ndarray:
        """(W,) the best length any run of any label found on each world (inf: none succeeded)."""
        with np.errstate(invalid="ignore"):
            b = np.where(np.isnan(self.best_run), np.inf, self.best_run)
        return b.min(axis=1) if b.size else np.full(len(self.worlds), np.inf)

    def relative(self) -> np.ndarray:
        """(W, L) score / world best (inf: failed; NaN: no score or no label succeeded on the world)."""
        wb = self.world_best[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = self.score / wb
        rel[~np.isfinite(wb).repeat(len(self.labels), axis=1)] = np.nan
        return rel

    def complete(self, cols=None) -> np.ndarray:
        """Rows where every label of ``cols`` has a score and at least one of them succeeded."""
        s = self.score if cols is None else self.score[:, cols]
        if s.shape[1] == 0:
            return np.zeros(len(self.worlds), dtype=bool)
        return ~np.isnan(s).any(axis=1) & np.isfinite(s).any(axis=1)


def stage_table(records, worlds, names, stage: str, labels) -> StageTable:
    idx = {w: i for i, w in enumerate(worlds)}
    col = {lab: j for j, lab in enumerate(labels)}
    vals = [[[] for _ in labels] for _ in worlds]
    for r in records:
        if r.get("stage") != stage or r.get("status") == "error":
            continue
        i, j = idx.get(r.get("scenario_hash")), col.get(r.get("label"))
        if i is None or j is None:
            continue
        vals[i][j].append(_value(r))
    W, L = len(worlds), len(labels)
    score = np.full((W, L), np.nan)
    best = np.full((W, L), np.nan)
    runs = np.zeros((W, L), dtype=int)
    ok = np.zeros((W, L), dtype=int)
    for i in range(W):
        for j in range(L):
            v = vals[i][j]
            if not v:
                continue
            a = np.asarray(v, dtype=float)
            score[i, j] = float(np.median(a))  # inf when more than half of the runs failed
            best[i, j] = float(a.min())
            runs[i, j] = len(a)
            ok[i, j] = int(np.isfinite(a).sum())
    return StageTable(stage, list(labels), list(worlds), list(names), score, best, runs, ok)


def family_tables(meta, records, fam) -> list[StageTable]:
    """One :class:`StageTable` per stage of the run, over the generated worlds of a family (an entry of
    the run's ``meta["families"]``)."""
    shas = [w["sha256"] for w in fam["worlds"]]
    names = [w["name"] for w in fam["worlds"]]
    inside = set(shas)
    runs = [r for r in records if r["scenario_hash"] in inside]
    tables = []
    for stage in meta["stages"]:
        labels = stage_labels(runs, stage, meta["planners"])
        if labels:
            tables.append(stage_table(runs, shas, names, stage, labels))
    return tables


def _ranks(s: np.ndarray) -> np.ndarray:
    """Per-row ranks of scores (1 = shortest; equal scores, failures among them, share the mean rank)."""
    from scipy.stats import rankdata

    return rankdata(s, axis=1)


def summary_rows(t: StageTable) -> list[dict]:
    """Per label: worlds, runs, success, worlds solved, relative length over solved worlds, best-on count,
    mean rank over the complete worlds."""
    rel = t.relative()
    wb = t.world_best
    full = t.complete()
    ranks = _ranks(t.score[full]) if full.any() else np.zeros((0, len(t.labels)))
    out = []
    for j, lab in enumerate(t.labels):
        has = ~np.isnan(t.score[:, j])
        r = rel[has & np.isfinite(rel[:, j]), j]
        best_on = int(np.sum(has & np.isfinite(wb) & (t.best_run[:, j] <= wb * (1 + TIE_RTOL))))
        out.append({
            "label": lab, "worlds": int(has.sum()), "runs": int(t.runs[:, j].sum()), "ok": int(t.ok[:, j].sum()),
            "worlds_solved": int(np.sum(has & (t.ok[:, j] > 0))),
            "worlds_score_finite": int(len(r)),
            "rel_median": float(np.median(r)) if len(r) else None,
            "rel_q1": float(np.percentile(r, 25)) if len(r) else None,
            "rel_q3": float(np.percentile(r, 75)) if len(r) else None,
            "rel_mean": float(np.mean(r)) if len(r) else None,
            "best_on": best_on,
            "mean_rank": float(ranks[:, j].mean()) if len(ranks) else None,
            "rank_worlds": int(len(ranks)),
        })
    return out


def friedman(t: StageTable) -> dict:
    """The Friedman test over the complete worlds: {n, k, statistic, p} (statistic/p None if not computable)."""
    full = t.complete()
    n, k = int(full.sum()), len(t.labels)
    res = {"n": n, "k": k, "statistic": None, "p": None, "why": ""}
    if k < 3:
        res["why"] = f"needs at least 3 planners ({k} here)"
        return res
    if n < 2:
        res["why"] = f"needs at least 2 worlds with every planner measured ({n} here)"
        return res
    ranks = _ranks(t.score[full])
    if np.all(ranks == ranks[:, :1]):
        res.update(statistic=0.0, p=1.0, why="every world a tie")
        return res
    from scipy.stats import friedmanchisquare

    st = friedmanchisquare(*[ranks[:, j] for j in range(k)])
    res.update(statistic=float(st.statistic), p=float(st.pvalue))
    return res


def holm(pvalues) -> list:
    """Holm's step-down adjusted p-values (None stays None)."""
    idx = [i for i, p in enumerate(pvalues) if p is not None]
    m = len(idx)
    order = sorted(idx, key=lambda i: pvalues[i])
    adj = [None] * len(pvalues)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        adj[i] = running
    return adj


def _log_ratio_diffs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """log(a/b) per world; a failure on one side beats every finite difference (on both: a tie, though the
    pairs leave such worlds out)."""
    fa, fb = np.isfinite(a), np.isfinite(b)
    d = np.zeros(len(a))
    both = fa & fb
    with np.errstate(divide="ignore", invalid="ignore"):
        d[both] = np.log(a[both] / b[both])
    d[np.abs(d) < TIE_RTOL] = 0.0
    big = 2.0 * (np.abs(d[both]).max() if both.any() else 0.0) + 1.0
    d[~fa & fb] = big       # A failed: A is worse
    d[fa & ~fb] = -big      # B failed
    return d


def pairwise(t: StageTable, pairs) -> list[dict]:
    """Wilcoxon signed-rank per pair (A, B) over the worlds where both have a score and one succeeded,
    with Holm's correction over the pairs given. Negative median log ratio: A shorter."""
    from scipy.stats import wilcoxon

    col = {lab: j for j, lab in enumerate(t.labels)}
    rows = []
    for a, b in pairs:
        if a not in col or b not in col:
            continue
        ja, jb = col[a], col[b]
        use = t.complete([ja, jb])
        sa, sb = t.score[use, ja], t.score[use, jb]
        d = _log_ratio_diffs(sa, sb)
        both = np.isfinite(sa) & np.isfinite(sb)
        row = {"a": a, "b": b, "n": int(use.sum()), "a_better": int((d < 0).sum()), "ties": int((d == 0).sum()),
               "b_better": int((d > 0).sum()),
               "median_ratio": float(np.exp(np.median(d[both]))) if both.any() else None,
               "statistic": None, "p": None}
        nz = d[d != 0]
        if len(nz) == 0 and row["n"]:
            row["p"] = 1.0
        elif len(nz) >= 1:
            try:
                res = wilcoxon(nz, zero_method="wilcox", alternative="two-sided")
                row["statistic"], row["p"] = float(res.statistic), float(res.pvalue)
            except ValueError:
                pass
        rows.append(row)
    for row, adj in zip(rows, holm([r["p"] for r in rows])):
        row["p_holm"] = adj
        if row["n"] < MIN_WORLDS:
            row["verdict"] = f"no verdict: {row['n']} worlds < {MIN_WORLDS}"
        elif adj is None:
            row["verdict"] = "not computable"
        elif adj < ALPHA:
            row["verdict"] = (f"A shorter (Holm p < {ALPHA:g})" if row["a_better"] > row["b_better"]
                              else f"B shorter (Holm p < {ALPHA:g})")
        else:
            row["verdict"] = f"no significant difference (Holm p >= {ALPHA:g})"
    return rows


def profile(t: StageTable, taus=None) -> dict:
    """Dolan-Moré performance profiles over the complete worlds: {"taus", "rho": {label: array}, "n",
    "max_ratio"}. With ``taus`` None, a grid from 1 to just past the largest finite ratio."""
    full = t.complete()
    s = t.score[full]
    n = int(full.sum())
    if n == 0:
        return {"taus": np.array([1.0]), "rho": {lab: np.array([0.0]) for lab in t.labels}, "n": 0,
                "max_ratio": 1.0}
    best = s.min(axis=1, keepdims=True)
    ratio = s / best
    finite = ratio[np.isfinite(ratio)]
    top = float(finite.max()) if finite.size else 1.0
    if taus is None:
        taus = np.unique(np.concatenate([np.geomspace(1.0, max(top * 1.05, 1.01), 400), finite]))
    taus = np.asarray(taus, dtype=float)
    rho = {lab: np.array([(ratio[:, j] <= tau * (1 + TIE_RTOL)).mean() for tau in taus])
           for j, lab in enumerate(t.labels)}
    return {"taus": taus, "rho": rho, "n": n, "max_ratio": top}


def pairs_that_matter(labels, stage: str) -> list[tuple[str, str]]:
    """The pairs tested: each ACO variant (the paper's four, then any other planner of the registry's family
    "aco") vs aco-traditional, vs astar, vs astar-layered (raw and spline stages); after refinement each seed
    kind vs the straight line and each planner's raw path vs its spline."""
    from .common import STRAIGHT, aco_planners, info, inner_planner, label

    present = set(labels)
    pairs = []
    if stage in ("raw", "spline"):
        wrap = (lambda p: p) if stage == "raw" else (lambda p: label("spline", p))

        def colony(lab):
            try:
                return info(inner_planner(lab)).family == "aco"
            except ValueError:
                return False

        # the paper's variants first, then any other colony variant run (a registered family "aco")
        variants = list(aco_planners()) + [inner_planner(lab) for lab in labels
                                           if colony(lab) and inner_planner(lab) not in aco_planners()]
        for v in variants:
            for ref in ("aco-traditional", "astar", "astar-layered"):
                if v != ref and wrap(v) in present and wrap(ref) in present:
                    pairs.append((wrap(v), wrap(ref)))
        return pairs
    straight = label("refined", STRAIGHT)
    for lab in labels:
        if lab != straight and straight in present:
            pairs.append((lab, straight))
    for lab in labels:
        inner = lab[len("refined("):-1]
        if inner.startswith("spline("):
            raw = label("refined", inner_planner(inner))
            if raw in present:
                pairs.append((lab, raw))
    return pairs
