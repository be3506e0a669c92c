"""Tables of the benchmark (printed and written to summary.md) and the output files.

Every verdict here is computed from the runs; the paper's figures
(:data:`benchmarks.common.PAPER`) enter only as the claims being tested and as
the published ratios shown beside ours.

Statistics: medians with the inter-quartile range [q1-q3] and the min-max
range over seed indices; lengths, iterations and geometry over the runs that
succeeded (a path was found *and* the independent check found it
collision-free), success rates over all runs. Deterministic planners have one
run per scenario and are marked "(det.)". OMPL's planners are reference rows
(marked "(ref.)" with their budget, e.g. ``ompl-rrtstar@1s``): not the paper's
algorithms, run on the first ``--ompl-seeds`` seeds and, under a wall-clock
budget, not reproducible; the note above the tables says so.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .common import ACO_PLANNERS, PAPER, PAPER_NAMES, STRAIGHT, is_ompl, is_reference, jsonable, label, split_spec
from .store import write_json_atomic, write_ompl_db, write_text_atomic

__all__ = ["write_outputs", "summary_markdown", "paper_comparison"]


# ------------------------------------------------------------------------------ helpers

def _vals(runs, field, only_ok=True):
    out = []
    for r in runs:
        if only_ok and not _ok(r):
            continue
        v = r.get(field)
        if v is None:
            continue
        if isinstance(v, (int, float)) and math.isfinite(v):
            out.append(float(v))
    return out


def _ok(r) -> bool:
    """A successful run: a path, and the independent check passed (refined: our feasibility verdict)."""
    if not r.get("path_m"):
        return False
    if r.get("stage") == "refined":
        return bool(r.get("feasible"))
    return bool(r.get("collision_free"))


def _has_path(r) -> bool:
    return bool(r.get("path_m"))


def _fmt(x, digits=1):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, float) and (abs(x) < 10 ** -(digits + 1)) and x != 0:
        return f"{x:.2e}"
    return f"{x:.{digits}f}"


def _med(vals):
    return float(np.median(vals)) if vals else None


def _stat(vals, digits=1, spread=True, det=False):
    """'median [q1–q3] (min–max)' or '—'."""
    if not vals:
        return "—"
    a = np.asarray(vals, dtype=float)
    m = _fmt(float(np.median(a)), digits)
    if len(a) == 1 or not spread:
        return m + (" (det.)" if det else "")
    q1, q3 = np.percentile(a, [25, 75])
    return f"{m} [{_fmt(float(q1), digits)}–{_fmt(float(q3), digits)}]"


def _range(vals, digits=1):
    if not vals:
        return "—"
    a = np.asarray(vals)
    if len(a) == 1:
        return _fmt(float(a[0]), digits)
    return f"{_fmt(float(a.min()), digits)}–{_fmt(float(a.max()), digits)}"


def _sci(vals):
    """Median in scientific notation (smoothness, curvature)."""
    if not vals:
        return "—"
    a = np.asarray(vals, dtype=float)
    m = float(np.median(a))
    if len(a) == 1:
        return f"{m:.3g}"
    q1, q3 = np.percentile(a, [25, 75])
    return f"{m:.3g} [{q1:.3g}–{q3:.3g}]"


def _rate(runs, pred=_ok):
    n = len(runs)
    if n == 0:
        return "—"
    k = sum(1 for r in runs if pred(r))
    return f"{k}/{n} ({100.0 * k / n:.0f}%)"


def _table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _by_label(records):
    out: dict[str, list] = {}
    for r in records:
        out.setdefault(r["label"], []).append(r)
    return out


def _scenario_groups(records):
    groups: dict[str, list] = {}
    for r in records:
        groups.setdefault(r["scenario_hash"], []).append(r)
    return groups


def _paper_key(sc_name: str) -> str | None:
    return sc_name if sc_name in PAPER else None


#: display names of OMPL's planners (acoplan.ompl_planners registry names)
OMPL_NAMES = {"ompl-rrtstar": "OMPL RRT*", "ompl-bitstar": "OMPL BIT*", "ompl-informedrrtstar": "OMPL Informed RRT*",
              "ompl-sorrtstar": "OMPL Sorted RRT*", "ompl-aorrtc": "OMPL AORRTC", "ompl-rrtconnect": "OMPL RRT-Connect",
              "ompl-prmstar": "OMPL PRM*", "ompl-fmt": "OMPL FMT*", "ompl-bfmt": "OMPL BFMT*"}


def display_name(lab: str) -> str:
    """The row name of a label: the paper's name, or for OMPL ``OMPL RRT* — reference, 1 s budget``."""
    if lab in PAPER_NAMES:
        return PAPER_NAMES[lab]
    for stage in ("spline", "refined"):
        if lab.startswith(stage + "("):
            return f"{display_name(lab[len(stage) + 1:-1])} ({'smoothed' if stage == 'spline' else 'refined'})"
    if is_ompl(lab):
        base, budget = split_spec(lab)
        b = f", {budget.describe()} budget" if budget is not None else ""
        return f"{OMPL_NAMES.get(base, base)} — reference{b}"
    return lab


def _ref_mark(lab: str) -> str:
    return " (ref.)" if is_reference(lab) else ""


# ------------------------------------------------------------------------------ table 1

def _paper_table(runs_by_label, planners, sc) -> str:
    rows = []
    pk = _paper_key(sc.name)
    order = [p for p in ACO_PLANNERS if p in planners]
    if "aco-proposed" in planners:
        order.append("spline(aco-proposed)")
    order += [p for p in planners if p not in ACO_PLANNERS]
    for lab in order:
        runs = runs_by_label.get(lab, [])
        if not runs:
            continue
        det = runs[0].get("deterministic", False)
        ref = is_reference(lab)
        lens = _vals(runs, "length_m")
        its = _vals(runs, "iterations")
        name = display_name(lab)
        its_cell = "N/A" if det or lab.startswith("spline(") else _stat(its, 0)
        if lab.startswith("spline("):
            its_cell = "(from raw)"
        elif ref and its:
            its_cell += " (OMPL iterations)"
        rows.append([
            f"{name} (`{lab}`)",
            f"{len(runs)}" + (" (det.)" if det else "") + _ref_mark(lab),
            _stat(lens, 1, det=det),
            _range(lens, 1),
            its_cell,
            _sci(_vals(runs, "smoothness")),
            _sci(_vals(runs, "max_curvature_per_m")),
            "— (C² curve)" if lab.startswith("spline(") else _stat(_vals(runs, "turning_points"), 0),
            _rate(runs),
            _stat(_vals(runs, "time_s", only_ok=False), 2),
            "— (reference)" if ref else _paper_cell(pk, lab),
        ])
    header = ["Algorithm", "Runs", "Optimal path length (m) median [IQR]", "min–max (m)",
              "Optimal iterations median [IQR]", "Smoothness: OMPL (1/m²)", "Max curvature (1/m)",
              "Turning points", "Obstacle avoidance success", "Planning time (s)",
              "Paper: length (m) / iterations"]
    return _table(header, rows)


def _paper_cell(pk, lab) -> str:
    if pk is None or lab not in PAPER[pk]:
        return "—"
    length, it = PAPER[pk][lab]
    return f"{length:.2f} / {it if it is not None else 'N/A'}"


def _spline_table(runs_by_label, planners, sc) -> str:
    kmax = 1.0 / sc.vehicle.min_turn_radius_m
    rows = []
    for p in planners:
        runs = runs_by_label.get(f"spline({p})", [])
        if not runs:
            continue
        raw = runs_by_label.get(p, [])
        curv = _vals(runs, "max_curvature_per_m", only_ok=False)
        under = sum(1 for c in curv if c <= kmax)
        rows.append([
            f"`spline({p})`" + _ref_mark(p), len(runs), _rate(raw), _rate(runs, _has_path),
            _rate(runs), _stat(_vals(runs, "length_m", only_ok=False), 1),
            _sci(curv), f"{under}/{len(curv)}" if curv else "—",
            _stat(_vals(runs, "min_clearance_m", only_ok=False), 1),
        ])
    header = ["Spline of", "Runs", "raw path collision-free", "spline made", "spline collision-free",
              "Length (m)", f"Max curvature (1/m; limit {kmax:.3g})", "within 1/R_min", "Min clearance (m)"]
    return _table(header, rows)


# ------------------------------------------------------------------------------ table 2

def _seeding_table(runs_by_label, planners, sc) -> str:
    kinds = [STRAIGHT]
    for p in planners:
        kinds += [p, f"spline({p})"]
    v = sc.vehicle
    rows = []
    for kind in kinds:
        runs = runs_by_label.get(label("refined", kind), [])
        if not runs:
            continue
        traj = [r for r in runs if _has_path(r)]
        rows.append([
            f"`{kind}`" + _ref_mark(kind), len(runs), _rate(runs),
            _rate(runs, lambda r: bool(r.get("claimed_feasible"))),
            _rate(traj, lambda r: bool(r.get("collision_free"))) if traj else "—",
            _stat(_vals(traj, "length_m", only_ok=False), 1),
            _sci(_vals(traj, "max_curvature_per_m", only_ok=False)),
            _stat(_vals(traj, "max_speed_mps", only_ok=False), 2),
            _stat(_vals(traj, "min_clearance_m", only_ok=False), 1),
            _stat(_vals(runs, "iterations", only_ok=False), 0),
            _stat(_vals(runs, "time_s", only_ok=False), 2),
        ])
    header = ["Seed kind", "Runs", "Refined feasible (verified)", "trajopt says feasible",
              "collision-free", "Length (m)", f"Max curvature (1/m; limit {1 / v.min_turn_radius_m:.3g})",
              f"Max speed (m/s; limit {v.v_max_mps:g})", f"Min clearance (m; required {sc.clearance_m:g})",
              "SCP iterations", "Solve time (s)"]
    return _table(header, rows)


# ------------------------------------------------------------------------------ table 3

# (description, metric, A, B): the paper's claim is "metric(A) < metric(B)"
CLAIMS = (
    ("length proposed / traditional", "length_m", "aco-proposed", "aco-traditional"),
    ("length proposed / A*", "length_m", "aco-proposed", "astar"),
    ("length heuristic-only / traditional", "length_m", "aco-heuristic", "aco-traditional"),
    ("length heuristic+evaporation / traditional", "length_m", "aco-heuristic-evaporation", "aco-traditional"),
    ("length heuristic+evaporation / heuristic-only", "length_m", "aco-heuristic-evaporation", "aco-heuristic"),
    ("length proposed / heuristic+evaporation", "length_m", "aco-proposed", "aco-heuristic-evaporation"),
    ("iterations proposed / traditional", "iterations", "aco-proposed", "aco-traditional"),
    ("iterations heuristic-only / traditional", "iterations", "aco-heuristic", "aco-traditional"),
    ("iterations heuristic+evaporation / traditional", "iterations", "aco-heuristic-evaporation",
     "aco-traditional"),
    ("iterations heuristic+evaporation / heuristic-only", "iterations", "aco-heuristic-evaporation",
     "aco-heuristic"),
    ("iterations proposed / heuristic+evaporation", "iterations", "aco-proposed", "aco-heuristic-evaporation"),
)
ORDER = ("aco-traditional", "aco-heuristic", "aco-heuristic-evaporation", "aco-proposed")
_SHORT = {"aco-traditional": "traditional", "aco-heuristic": "heuristic", "aco-heuristic-evaporation":
          "heuristic+evap", "aco-proposed": "proposed", "astar": "A*", "astar-layered": "A*-layered"}


def _paired_win(a_runs, b_runs, metric):
    """Fraction of seed pairs with A < B (paired by seed index; against a deterministic B, each A run)."""
    a = {r["seed_index"]: r.get(metric) for r in a_runs if _ok(r) and r.get(metric) is not None}
    b = {r["seed_index"]: r.get(metric) for r in b_runs if _ok(r) and r.get(metric) is not None}
    if not a or not b:
        return None, 0
    if len(b) == 1 and b_runs and b_runs[0].get("deterministic"):
        bv = next(iter(b.values()))
        pairs = [(x, bv) for x in a.values()]
    elif len(a) == 1 and a_runs and a_runs[0].get("deterministic"):
        av = next(iter(a.values()))
        pairs = [(av, y) for y in b.values()]
    else:
        common = sorted(set(a) & set(b))
        pairs = [(a[i], b[i]) for i in common]
    if not pairs:
        return None, 0
    return sum(1 for x, y in pairs if x < y) / len(pairs), len(pairs)


def _mwu(a, b):
    """One-sided Mann-Whitney U p-value for A < B (None when it cannot be computed)."""
    if len(a) < 2 or len(b) < 2:
        return None
    try:
        from scipy.stats import mannwhitneyu

        return float(mannwhitneyu(a, b, alternative="less").pvalue)
    except Exception:
        return None


def paper_comparison(runs_by_label, sc_name: str) -> tuple[list, list]:
    """(rows of claim checks, sentences on the orderings), computed from the runs."""
    pk = _paper_key(sc_name)
    paper = PAPER.get(pk, {}) if pk else {}
    rows = []
    results = {}
    for desc, metric, a, b in CLAIMS:
        ar, br = runs_by_label.get(a, []), runs_by_label.get(b, [])
        if not ar or not br:
            continue  # a planner of the claim was not run
        av, bv = _vals(ar, metric), _vals(br, metric)
        idx = 0 if metric == "length_m" else 1
        pa, pb = paper.get(a, (None, None))[idx], paper.get(b, (None, None))[idx]
        pratio = pa / pb if pa is not None and pb else None
        src = "paper" if pratio is not None else ""
        if pratio is None and pk is None:
            cp = PAPER["complex"]
            if a in cp and b in cp and cp[a][idx] is not None and cp[b][idx] is not None:
                pratio, src = cp[a][idx] / cp[b][idx], "paper (complex table)"
        ma, mb = _med(av), _med(bv)
        if ma is None or mb is None:
            verdict, ours = "not measured (no successful runs)" if (ar and br) else "not measured (not run)", None
        else:
            ours = ma / mb if mb else None
            if ma < mb:
                verdict = "reproduces"
            elif ma == mb:
                verdict = "does not reproduce (tie)"
            else:
                verdict = "does not reproduce (reversed)"
        win, npairs = _paired_win(ar, br, metric)
        p = _mwu(av, bv)
        results[(metric, a, b)] = (ma, mb, verdict)
        rows.append([desc, f"{pratio:.3f}" if pratio is not None else "—", src or "—",
                     f"{ours:.3f}" if ours is not None else "—",
                     f"{_fmt(ma, 1 if metric == 'length_m' else 0)} vs {_fmt(mb, 1 if metric == 'length_m' else 0)}",
                     f"{100 * win:.0f}% of {npairs}" if win is not None else "—",
                     f"{p:.3g}" if p is not None else "—", verdict])
    sentences = []
    for metric, what in (("length_m", "path length"), ("iterations", "optimal iterations")):
        meds = {p: _med(_vals(runs_by_label.get(p, []), metric)) for p in ORDER}
        present = [p for p in ORDER if meds[p] is not None]
        if not any(runs_by_label.get(p) for p in ORDER):
            continue
        if len(present) < 2:
            sentences.append(f"Ordering of {what} traditional > heuristic > heuristic+evap > proposed: "
                             f"not measured (it needs at least 2 of the 4 variants with successful runs; "
                             f"{len(present)} here).")
            continue
        pairs = list(zip(present[:-1], present[1:]))
        held = [(x, y) for x, y in pairs if meds[x] > meds[y]]
        failed = [(x, y) for x, y in pairs if not meds[x] > meds[y]]
        ours = " ".join(
            f"{_SHORT[p]} {_fmt(meds[p], 1 if metric == 'length_m' else 0)}" + (
                "" if i == len(present) - 1 else (" >" if meds[p] > meds[present[i + 1]] else " ≤"))
            for i, p in enumerate(present))
        missing = [p for p in ORDER if p not in present]
        if not failed and not missing:
            verdict = "REPRODUCES (every adjacent relation holds by medians)"
        elif not failed:
            verdict = f"holds among the measured variants (missing: {', '.join(_SHORT[p] for p in missing)})"
        else:
            verdict = ("DOES NOT REPRODUCE: " + ", ".join(f"{_SHORT[x]} > {_SHORT[y]} fails" for x, y in failed)
                       + (f"; holds: {', '.join(f'{_SHORT[x]} > {_SHORT[y]}' for x, y in held)}" if held else ""))
        sentences.append(f"Ordering of {what}, paper: traditional > heuristic > heuristic+evap > proposed. "
                         f"Ours (medians): {ours}. Verdict: {verdict}.")
    return rows, sentences


def _paper_section(runs_by_label, sc) -> str:
    rows, sentences = paper_comparison(runs_by_label, sc.name)
    header = ["Claim (A / B < 1)", "Paper ratio", "Source", "Our ratio of medians", "Our medians A vs B",
              "A < B in paired seeds", "Mann–Whitney p (A < B)", "Verdict (direction, by medians)"]
    if rows:
        parts = [_table(header, rows), ""]
    else:
        parts = ["No pair of the paper's algorithms was run on this scenario.", ""]
    parts += [f"- {s}" for s in sentences]
    for p in ORDER:
        runs = [r for r in runs_by_label.get(p, []) if _ok(r)]
        its = _vals(runs, "iterations")
        rmax = [((r.get("config") or {}).get("config") or {}).get("n_iterations") for r in runs]
        rmax = [x for x in rmax if x]
        if its and rmax and np.median(its) >= 0.9 * max(rmax):
            parts.append(f"- `{p}`: median optimal iteration {np.median(its):.0f} of R_max = {max(rmax)}: still "
                         f"improving when the budget ends, so its iteration count is censored at the budget and "
                         f"its length is budget-limited.")
    # A* baselines and the layered graph's optimum
    prop = _med(_vals(runs_by_label.get("aco-proposed", []), "length_m"))
    lay = _med(_vals(runs_by_label.get("astar-layered", []), "length_m"))
    ast = _med(_vals(runs_by_label.get("astar", []), "length_m"))
    if prop is not None and lay is not None:
        parts.append(f"- astar-layered is optimal on the ACO's own graph ({_fmt(lay)} m), so no ACO run can be "
                     f"shorter: the proposed method's median is {100 * (prop / lay - 1):.2f}% above it.")
    if prop is not None and ast is not None:
        rel = "shorter" if prop < ast else "not shorter"
        parts.append(f"- The paper's proposed method beats A* (1605.06 < 1631.92 m simple, 1725.53 < 1754.71 m "
                     f"complex); here it is {rel} than A* on the 26-grid ({_fmt(prop)} vs {_fmt(ast)} m). The two "
                     f"run on different graphs (layered ±2-cell steps vs 26-neighbour grid), so either order is "
                     f"possible.")
    pk = _paper_key(sc.name)
    if pk and prop is not None and "aco-proposed" in PAPER[pk]:
        parts.append(f"- Absolute length: paper {PAPER[pk]['aco-proposed'][0]:.2f} m, ours {_fmt(prop)} m. The "
                     f"paper publishes neither peaks nor start/goal (1.6–2 km paths in a 10 km world), so absolute "
                     f"lengths cannot be matched; only ratios and orderings are compared.")
    return "\n".join(parts)


# ------------------------------------------------------------------------------ summary

def _ompl_rows_note(meta, runs) -> str:
    """The paragraph under table 1 on its OMPL reference rows (budgets, seeds, determinism)."""
    om = meta.get("ompl") or {}
    raw = [r for r in runs if r.get("stage") == "raw" and is_ompl(r["planner"])]
    why = {}
    for r in raw:
        t = (r.get("info") or {}).get("terminated_by") or r.get("status")
        why[t] = why.get(t, 0) + 1
    others = "" if om.get("seeds") == meta["seeds"] else f", not the {meta['seeds']} of the ACO rows"
    text = (f"*OMPL reference rows* (`{'`, `'.join(om.get('planners') or sorted({r['planner'] for r in raw}))}`): "
            f"OMPL's planners on the scenario's own clearance model (acoplan.ompl_planners: path-length objective, "
            f"certified motion checks, OMPL's path simplification, the result re-verified), "
            f"{om.get('seeds', '?')} seed(s) each (seed indices 0..{(om.get('seeds') or 1) - 1}, the same seeds as the "
            f"ACO variants'){others}. They are references for the paper's "
            "algorithms, not part of its claims. Planning time includes setup and simplification; their iterations "
            "are OMPL's iteration counter at the final best (one sample each), not comparable with ACO iterations. "
            f"Ended by: {', '.join(f'{k} {v}' for k, v in sorted(why.items())) or '—'}.")
    if om.get("wall_clock", True):
        text += (" **Under a wall-clock budget these numbers are not deterministic**: the iterations OMPL gets in "
                 "the budget depend on the machine's speed and load (and on --jobs), so a rerun in a new --out "
                 "gives other paths, lengths and refinements; the ACO, A* and straight-line rows are reproducible.")
    return text


def summary_markdown(meta, records, scenarios) -> str:
    planners = meta["planners"]
    parts = [f"# acoplan benchmark", "",
             f"`{meta['command']}`", "",
             f"{meta['date']} on {meta['hostname']} ({meta['cpuinfo']}), --jobs {meta['jobs']}; "
             f"{meta['runs_total']} runs ({meta['executed_runs']} executed now, {meta['reused_runs']} reused from "
             f"runs.jsonl); wall time {meta['wall_time_s']:.1f} s.", ""]
    for n in meta.get("notes", []):
        parts += [f"**{n}**", ""]
    parts += [
        "Statistics: median [inter-quartile range] over seed indices; lengths, iterations and geometry over "
        "successful runs only (a path was found and the independent check — acoplan.check_path plus a dense "
        "vertical-gap test against the analytic terrain — found it collision-free); success rates over all runs. "
        f"Stochastic planners: {meta['seeds']} seed(s) each; deterministic planners (astar, astar-layered) "
        "run once per scenario, marked (det.); OMPL reference planners (if run) are marked (ref.) with their "
        "budget in the name. Smoothness is OMPL's (sum of (2θ/(a+b))², lower is smoother) on "
        "the waypoints for raw paths and on the curve resampled at the cell size for splines and trajectories; "
        "max curvature of raw paths is the Menger curvature at the vertices (a true corner is not flyable at "
        "any curvature), of splines analytic, of trajectories |v×a|/|v|³.", ""]
    groups = _scenario_groups(records)
    for ref in meta["scenarios"]:
        runs = groups.get(ref["sha256"], [])
        sc = scenarios[ref["sha256"]]
        rbl = _by_label(runs)
        straight = float(np.linalg.norm(sc.goal - sc.start))
        parts += [f"## Scenario `{sc.name}` ({ref['path']})", "",
                  f"World {' x '.join(f'{s:g}' for s in sc.world.size_m)} m, cell {sc.cell.min():g} m, "
                  f"{len(sc.peaks)} peaks, clearance {sc.clearance_m:g} m; straight-line distance start→goal "
                  f"{straight:.1f} m (a lower bound of every length).", ""]
        parts += ["### 1. The paper's table", "", _paper_table(rbl, planners, sc), ""]
        if any(is_reference(lab) for lab in rbl):
            parts += [_ompl_rows_note(meta, runs), ""]
        if any(lab.startswith("spline(") for lab in rbl):
            parts += ["#### Spline stage of every planner", "", _spline_table(rbl, planners, sc), ""]
        if any(lab.startswith("refined(") for lab in rbl):
            om = meta.get("ompl") or {}
            ompl_txt = (f", the first {om.get('refine_seeds')} of each OMPL reference planner and budget (marked "
                        "(ref.); wall-clock budgets: not reproducible)" if om.get("planners") else "")
            parts += ["### 2. Seeding comparison of the Drake refinement", "",
                      f"Refined from the first {meta['refine_seeds']} seed(s) of each stochastic planner{ompl_txt}, once "
                      "for deterministic ones and the straight line. \"Refined feasible (verified)\": a trajectory, "
                      "collision-free by our independent check and within v_max, a_max and 1/R_min by our own "
                      "evaluation of its samples; \"trajopt says feasible\" is the refinement's own claim. Other "
                      "columns: medians over the runs that produced a trajectory.", "",
                      _seeding_table(rbl, planners, sc), ""]
        parts += ["### 3. The paper's published figures beside ours", "", _paper_section(rbl, sc), ""]
        errs = [r for r in runs if r.get("status") == "error"]
        if errs:
            parts += ["### Errors", ""]
            parts += [f"- `{r['label']}` seed {r['seed_index']}: {r['message']}" for r in errs[:20]]
            parts.append("")
    figs = meta.get("figures") or []
    if figs:
        parts += ["## Figures", ""] + [f"- ![{Path(f).stem}]({Path(f).name})" for f in figs] + [""]
    parts += ["## Files", "",
              "- `runs.jsonl`: durable run log (resume key per run); `results.json`: the runs of this request; "
              "`results.db`: OMPL benchmark database (Planner Arena: `plannerarena.database.load_database`); "
              "`ompl_logs/<scenario>.log`: the same runs as OMPL benchmark logs "
              "(`ompl_benchmark_statistics.py -d benchmark.db ompl_logs/*.log`).",
              ""]
    return "\n".join(parts)


def write_outputs(out: Path, meta: dict, records: list[dict], scenarios: dict, plots: bool = True) -> None:
    out = Path(out)
    figs = []
    if plots:
        from . import figures

        figs = figures.make_all(out, meta, records, scenarios)
    meta["figures"] = [str(f) for f in figs]
    experiments = []
    for ref in meta["scenarios"]:
        sc = scenarios[ref["sha256"]]
        runs = [r for r in records if r["scenario_hash"] == ref["sha256"]]
        try:
            setup = Path(ref["path"]).read_text()
        except OSError:
            setup = ""
        experiments.append({
            "name": sc.name, "scenario_hash": ref["sha256"],
            "totaltime": float(sum(r.get("wall_s") or 0.0 for r in runs)), "timelimit": 0.0, "memorylimit": 0.0,
            "runcount": meta["seeds"], "version": f"acoplan {meta['versions'].get('acoplan') or ''}".strip(),
            "hostname": meta["hostname"], "cpuinfo": meta["cpuinfo"], "date": meta["date"],
            "seed": meta["base_seed"], "setup": f"{meta['command']}\n\n{setup}"})
    write_ompl_db(out / "results.db", experiments, records)
    from .ompl_log import write_ompl_logs

    meta["ompl_logs"] = [str(f) for f in write_ompl_logs(out / "ompl_logs", experiments, records)]
    write_json_atomic(out / "results.json", jsonable({"meta": meta, "runs": records}))
    text = summary_markdown(meta, records, scenarios)
    write_text_atomic(out / "summary.md", text)
    print(text)
