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

The report fits the scenario: the paper's table, its published figures and
the "reproduces / does not reproduce" verdicts appear only for the paper's
scenarios (the bundled ``simple`` and ``complex``, unchanged: same content
hash). On a user's scenario the same claims are tested as hypotheses on that
data ("holds here / does not hold here"), with no published number beside
them. Below :data:`MIN_SEEDS_FOR_VERDICT` seeds a claim gets no verdict at
all, only its numbers. The worlds of a family (``--worlds``) get no section
each but one section per family with the statistics across its worlds
(benchmarks.stats: relative lengths, success, ranks and the Friedman test,
Wilcoxon–Holm pairs, performance profiles), and ``worlds.csv`` with the
per-world numbers.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .common import ACO_PLANNERS, PAPER, PAPER_NAMES, STRAIGHT, is_ompl, is_reference, jsonable, label, split_spec
from .stats import run_ok
from .store import write_json_atomic, write_ompl_db, write_text_atomic

__all__ = ["write_outputs", "summary_markdown", "paper_comparison", "is_paper_scenario", "family_section",
           "worlds_csv", "MIN_SEEDS_FOR_VERDICT"]

#: a claim on one scenario needs at least this many seeds (successful runs of the stochastic side) for a
#: verdict; below it the table gives the numbers and says "no verdict"
MIN_SEEDS_FOR_VERDICT = 5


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


#: a successful run: a path, and the independent check passed (refined: our feasibility verdict)
_ok = run_ok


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


def is_paper_scenario(ref: dict) -> bool:
    """The run's scenario is one of the paper's: the bundled file of that name, unchanged (same content)."""
    name = ref.get("name")
    if name not in PAPER:
        return False
    try:
        from acoplan.paths import scenarios_dir

        from .common import file_sha256

        return file_sha256(scenarios_dir() / f"{name}.toml") == ref.get("sha256")
    except (OSError, FileNotFoundError):
        return False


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

def _paper_table(runs_by_label, planners, sc, paper: bool | None = None) -> str:
    rows = []
    paper = _paper_key(sc.name) is not None if paper is None else paper
    pk = _paper_key(sc.name) if paper else None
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
        ] + (["— (reference)" if ref else _paper_cell(pk, lab)] if paper else []))
    header = ["Algorithm", "Runs", "Optimal path length (m) median [IQR]", "min–max (m)",
              "Optimal iterations median [IQR]", "Smoothness: OMPL (1/m²)", "Max curvature (1/m)",
              "Turning points", "Obstacle avoidance success", "Planning time (s)"]
    if paper:
        header.append("Paper: length (m) / iterations")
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

#: label prefixes of the refinement backends other than the default (benchmarks.run.refined_label)
_BACKEND_PREFIX = {"gcs": "gcs:"}
#: the seed kind of the seed-free GCS reference (benchmarks.run.SEED_FREE)
_SEED_FREE = "seed-free"


def _seeding_table(runs_by_label, planners, sc) -> str:
    """Table 2. With runs of a second backend (``--refine-backends scp gcs``) it gains a Backend column,
    the seed-free GCS reference row and each length relative to that reference; without, it is the
    table it always was."""
    kinds = [STRAIGHT]
    for p in planners:
        kinds += [p, f"spline({p})"]
    v = sc.vehicle
    others = [b for b, pre in _BACKEND_PREFIX.items()
              if any(lab.startswith(pre + "refined(") for lab in runs_by_label)]
    ref_len = None
    if others:
        ref_runs = runs_by_label.get(_BACKEND_PREFIX["gcs"] + label("refined", _SEED_FREE), [])
        ref_vals = _vals([r for r in ref_runs if _has_path(r)], "length_m")
        ref_len = float(np.median(ref_vals)) if ref_vals else None
        kinds = kinds + [_SEED_FREE]
    rows = []
    for kind in kinds:
        for backend in ["scp"] + others:
            lab = label("refined", kind) if backend == "scp" else _BACKEND_PREFIX[backend] + label("refined", kind)
            runs = runs_by_label.get(lab, [])
            if runs:
                rows.append(_seeding_row(kind, backend if others else None, runs, ref_len))
    header = ["Seed kind", "Runs", "Refined feasible (verified)", "trajopt says feasible",
              "collision-free", "Length (m)", f"Max curvature (1/m; limit {1 / v.min_turn_radius_m:.3g})",
              f"Max speed (m/s; limit {v.v_max_mps:g})", f"Min clearance (m; required {sc.clearance_m:g})",
              "SCP iterations", "Solve time (s)"]
    if others:
        header = header[:2] + ["Backend"] + header[2:6] + ["Length / seed-free GCS"] + header[6:]
    return _table(header, rows)


def _seeding_row(kind, backend, runs, ref_len):
    traj = [r for r in runs if _has_path(r)]
    row = _seeding_cells(kind, runs, traj)
    if backend is None:
        return row
    lens = _vals(traj, "length_m")
    rel = f"{float(np.median(lens)) / ref_len:.4f}" if (lens and ref_len) else "—"
    return row[:2] + [backend] + row[2:6] + [rel] + row[6:]


def _seeding_cells(kind, runs, traj):
    return [
        f"`{kind}`" + _ref_mark(kind), len(runs), _rate(runs),
        _rate(runs, lambda r: bool(r.get("claimed_feasible"))),
        _rate(traj, lambda r: bool(r.get("collision_free"))) if traj else "—",
        _stat(_vals(traj, "length_m", only_ok=False), 1),
        _sci(_vals(traj, "max_curvature_per_m", only_ok=False)),
        _stat(_vals(traj, "max_speed_mps", only_ok=False), 2),
        _stat(_vals(traj, "min_clearance_m", only_ok=False), 1),
        _stat(_vals(runs, "iterations", only_ok=False), 0),
        _stat(_vals(runs, "time_s", only_ok=False), 2),
    ]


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


def _sample(a_runs, b_runs, metric) -> int:
    """The sample a claim A < B rests on: successful runs of the stochastic side(s) (the smaller)."""
    def n(runs):
        return len(_vals(runs, metric))

    a_det = bool(a_runs and a_runs[0].get("deterministic"))
    b_det = bool(b_runs and b_runs[0].get("deterministic"))
    if a_det and b_det:
        return min(n(a_runs), n(b_runs))  # deterministic against deterministic: one pair, never a sample
    if b_det:
        return n(a_runs) if n(b_runs) else 0
    if a_det:
        return n(b_runs) if n(a_runs) else 0
    return min(n(a_runs), n(b_runs))


def paper_comparison(runs_by_label, sc_name: str, paper: bool | None = None,
                     min_seeds: int = MIN_SEEDS_FOR_VERDICT) -> tuple[list, list]:
    """(rows of claim checks, sentences on the orderings), computed from the runs.

    ``paper``: the scenario is one of the paper's (default: by name). Then each row has the paper's
    ratio and the verdict says whether our data reproduces it; otherwise the claims are tested as
    hypotheses on this scenario ("holds here"), with no published figure. Below ``min_seeds`` seeds
    (successful runs of the stochastic side) a row says "no verdict".
    """
    paper = _paper_key(sc_name) is not None if paper is None else paper
    pk = _paper_key(sc_name) if paper else None
    published = PAPER.get(pk, {}) if pk else {}
    rows = []
    for desc, metric, a, b in CLAIMS:
        ar, br = runs_by_label.get(a, []), runs_by_label.get(b, [])
        if not ar or not br:
            continue  # a planner of the claim was not run
        av, bv = _vals(ar, metric), _vals(br, metric)
        idx = 0 if metric == "length_m" else 1
        pa, pb = published.get(a, (None, None))[idx], published.get(b, (None, None))[idx]
        pratio = pa / pb if pa is not None and pb else None
        ma, mb = _med(av), _med(bv)
        n = _sample(ar, br, metric)
        if ma is None or mb is None:
            verdict, ours = "not measured (no successful runs)", None
        else:
            ours = ma / mb if mb else None
            if n < min_seeds:
                verdict = f"no verdict: {n} seed(s) < {min_seeds}"
            elif paper:
                verdict = ("reproduces" if ma < mb else
                           "does not reproduce (tie)" if ma == mb else "does not reproduce (reversed)")
            else:
                verdict = ("holds here" if ma < mb else
                           "does not hold here (tie)" if ma == mb else "does not hold here (reversed)")
        win, npairs = _paired_win(ar, br, metric)
        p = _mwu(av, bv)
        digits = 1 if metric == "length_m" else 0
        row = [desc]
        if paper:
            row += [f"{pratio:.3f}" if pratio is not None else "—"]
        row += [f"{ours:.3f}" if ours is not None else "—", f"{_fmt(ma, digits)} vs {_fmt(mb, digits)}",
                f"{100 * win:.0f}% of {npairs}" if win is not None else "—",
                f"{p:.3g}" if p is not None else "—", verdict]
        rows.append(row)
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
        fewest = min(len(_vals(runs_by_label.get(p, []), metric)) for p in present)
        if fewest < min_seeds:
            verdict = f"no verdict ({fewest} seed(s) < {min_seeds} for at least one variant)"
        elif not failed and not missing:
            verdict = ("REPRODUCES (every adjacent relation holds by medians)" if paper else
                       "holds here (every adjacent relation holds by medians)")
        elif not failed:
            verdict = f"holds among the measured variants (missing: {', '.join(_SHORT[p] for p in missing)})"
        else:
            verdict = (("DOES NOT REPRODUCE: " if paper else "does not hold here: ")
                       + ", ".join(f"{_SHORT[x]} > {_SHORT[y]} fails" for x, y in failed)
                       + (f"; holds: {', '.join(f'{_SHORT[x]} > {_SHORT[y]}' for x, y in held)}" if held else ""))
        claim = "paper" if paper else "the paper's claim, tested here"
        sentences.append(f"Ordering of {what}, {claim}: traditional > heuristic > heuristic+evap > proposed. "
                         f"Ours (medians): {ours}. Verdict: {verdict}.")
    return rows, sentences


def _paper_section(runs_by_label, sc, paper: bool | None = None) -> str:
    paper = _paper_key(sc.name) is not None if paper is None else paper
    rows, sentences = paper_comparison(runs_by_label, sc.name, paper)
    if paper:
        header = ["Claim (A / B < 1)", "Paper ratio", "Our ratio of medians", "Our medians A vs B",
                  "A < B in paired seeds", "Mann–Whitney p (A < B)", "Verdict (direction, by medians)"]
    else:
        header = ["Claim of the paper (A / B < 1)", "Ratio of medians here", "Medians A vs B",
                  "A < B in paired seeds", "Mann–Whitney p (A < B)", "On this scenario (direction, by medians)"]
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
        lead = ("The paper's proposed method beats A* (1605.06 < 1631.92 m simple, 1725.53 < 1754.71 m "
                "complex); here it is" if paper else "Here the proposed method is")
        parts.append(f"- {lead} {rel} than A* on the 26-grid ({_fmt(prop)} vs {_fmt(ast)} m). The "
                     f"two run on different graphs (layered ±2-cell steps vs 26-neighbour grid), so either order is "
                     f"possible.")
    pk = _paper_key(sc.name) if paper else None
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
             f"{meta['date']} on {meta['hostname']} ({meta['cpuinfo']}), {_where(meta)}; "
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
    fams = meta.get("families") or []
    fam_worlds = {w["sha256"] for f in fams for w in f["worlds"]}
    for ref in meta["scenarios"]:
        if ref["sha256"] in fam_worlds:  # a generated world: in its family's section
            continue
        runs = groups.get(ref["sha256"], [])
        sc = scenarios[ref["sha256"]]
        rbl = _by_label(runs)
        paper = is_paper_scenario(ref)
        straight = float(np.linalg.norm(sc.goal - sc.start))
        parts += [f"## Scenario `{sc.name}` ({ref['path']})", "",
                  f"World {' x '.join(f'{s:g}' for s in sc.world.size_m)} m, cell {sc.cell.min():g} m, "
                  f"{len(sc.peaks)} peaks, clearance {sc.clearance_m:g} m; straight-line distance start→goal "
                  f"{straight:.1f} m (a lower bound of every length).", ""]
        if paper:
            parts += ["### 1. The paper's table", "", _paper_table(rbl, planners, sc, paper=True), ""]
        else:
            parts += [f"### 1. Planners on `{sc.name}`", "",
                      f"`{sc.name}` is not one of the paper's scenarios (the bundled `simple` and `complex`): no "
                      "published figure is shown beside these numbers.", "",
                      _paper_table(rbl, planners, sc, paper=False), ""]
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
        if paper:
            parts += ["### 3. The paper's published figures beside ours", "",
                      f"A verdict needs at least {MIN_SEEDS_FOR_VERDICT} seeds (successful runs); below that a "
                      "row gives its numbers and says so.", "", _paper_section(rbl, sc, paper=True), ""]
        else:
            parts += [f"### 3. The paper's claims as hypotheses on `{sc.name}`", "",
                      f"The paper's claims (A shorter or faster than B), tested on this scenario's runs: whether "
                      f"they hold here, not whether the paper is reproduced (that needs its scenarios). A verdict "
                      f"needs at least {MIN_SEEDS_FOR_VERDICT} seeds (successful runs); below that a row gives its "
                      "numbers and says so.", "", _paper_section(rbl, sc, paper=False), ""]
        errs = [r for r in runs if r.get("status") == "error"]
        if errs:
            parts += ["### Errors", ""]
            parts += [f"- `{r['label']}` seed {r['seed_index']}: {r['message']}" for r in errs[:20]]
            parts.append("")
    for fam in fams:
        parts += [family_section(meta, records, fam), ""]
    figs = meta.get("figures") or []
    if figs:
        parts += ["## Figures", ""] + [f"- ![{Path(f).stem}]({Path(f).name})" for f in figs] + [""]
    parts += ["## Files", "",
              "- `runs.jsonl`: durable run log (resume key per run); `results.json`: the runs of this request; "
              "`results.db`: OMPL benchmark database (Planner Arena: `plannerarena.database.load_database`); "
              "`ompl_logs/<scenario>.log`: the same runs as OMPL benchmark logs "
              "(`ompl_benchmark_statistics.py -d benchmark.db ompl_logs/*.log`)."
              + (" `worlds/`: every generated world as a scenario file (run one alone: "
                 "`python -m benchmarks.run worlds/<family>-<hash>/<world>.toml`); `worlds.csv`: the per-world "
                 "numbers of the family tables." if fams else ""),
              ""]
    return "\n".join(parts)


def _where(meta) -> str:
    sched = meta.get("scheduler") or "local"
    if sched == "local":
        return f"--jobs {meta['jobs']}"
    return f"--scheduler {sched} ({meta.get('executor', '')})"


# ------------------------------------------------------------------------------ families

_STAGE_TITLE = {"raw": "Raw paths", "spline": "Cubic splines of the raw paths",
                "refined": "Refined trajectories, by seed kind (length of feasible trajectories)"}


def _p(x) -> str:
    return "—" if x is None else (f"{x:.2e}" if x < 1e-3 else f"{x:.3f}")


def family_section(meta, records, fam) -> str:
    """The statistics across the worlds of one family (benchmarks.stats), as markdown."""
    from .stats import (ALPHA, MIN_WORLDS, PROFILE_TAUS, family_tables, friedman, pairs_that_matter, pairwise,
                        profile, summary_rows)

    n = len(fam["worlds"])
    skipped = fam.get("skipped") or []
    redrawn = sum(1 for w in fam["worlds"] if w.get("draw", 1) > 1)
    a, b = fam["range"]
    parts = [f"## Family `{fam['name']}`: statistics across {n} generated worlds", "",
             f"{fam['path']} (content hash {fam['content_hash'][:8]}), worlds {a}:{b}: {fam['requested']} requested, "
             f"{n} generated" + (f" ({redrawn} redrawn: a first draw could not place start or goal)" if redrawn
                                else "") + f", **{len(skipped)} skipped**"
             + (" (start or goal could not be placed: " + "; ".join(f"world {k['index']}: {k['reason']}"
                                                                      for k in skipped[:5])
                + ("; ..." if len(skipped) > 5 else "") + ")" if skipped else "") + ".", "",
             f"{fam['summary']}. Scenario files of the worlds: `{fam['dir']}`.", "",
             "Per world, each planner's *score* is the median length over its runs there, a failed run (no path, "
             "or not collision-free by the independent check; refined: not feasible) counting as infinite; "
             "*relative length* is the score over the best length any run of any planner of the stage found on "
             "that world (medians [IQR] over the worlds where the score is finite). Ranks: per world by score "
             "(1 = best, ties share), averaged over the worlds where every planner has a score; Friedman test on "
             "them. Pairs: Wilcoxon signed-rank test on the per-world log ratio of scores (two-sided), Holm's "
             f"correction over the pairs of each table, significance level {ALPHA:g}. Performance profile: "
             "rho(tau), the fraction of worlds where a planner's score is within a factor tau of the best score "
             "there (Dolan & Moré)."
             + (f" Stochastic planners: {meta['seeds']} seed(s) per world." if meta.get("seeds") else ""), ""]
    if n < MIN_WORLDS:
        parts += [f"**{n} world(s): below the {MIN_WORLDS} a verdict needs. The tables give the numbers; no "
                  "test result below is a verdict.**", ""]
    for t in family_tables(meta, records, fam):
        rows = summary_rows(t)
        parts += [f"### {_STAGE_TITLE.get(t.stage, t.stage)}", ""]
        body = []
        for r in rows:
            rel = ("—" if r["rel_median"] is None else
                   f"{r['rel_median']:.3f} [{r['rel_q1']:.3f}–{r['rel_q3']:.3f}] (n={r['worlds_score_finite']})")
            body.append([f"`{r['label']}`" + _ref_mark(r["label"]), r["worlds"],
                         f"{r['ok']}/{r['runs']} ({100 * r['ok'] / r['runs']:.0f}%)" if r["runs"] else "—",
                         f"{r['worlds_solved']}/{r['worlds']}", rel,
                         "—" if r["rel_mean"] is None else f"{r['rel_mean']:.3f}", r["best_on"],
                         "—" if r["mean_rank"] is None else f"{r['mean_rank']:.2f}"])
        parts += [_table(["Planner", "Worlds", "Runs succeeded", "Worlds solved", "Relative length median [IQR]",
                          "Relative length mean", "Best on (worlds)", "Mean rank"], body), ""]
        fr = friedman(t)
        if fr["p"] is None:
            parts += [f"Friedman test: not computed ({fr['why']}).", ""]
        else:
            verdict = (f"no verdict ({fr['n']} worlds < {MIN_WORLDS})" if fr["n"] < MIN_WORLDS else
                       "the planners' ranks differ" if fr["p"] < ALPHA else "no significant difference in ranks")
            parts += [f"Friedman test over {fr['n']} worlds and {fr['k']} planners: chi² = {fr['statistic']:.2f}, "
                      f"p = {_p(fr['p'])}: {verdict}.", ""]
        pw = pairwise(t, pairs_that_matter(t.labels, t.stage))
        if pw:
            prow = [[f"`{r['a']}` vs `{r['b']}`", r["n"], f"{r['a_better']} / {r['ties']} / {r['b_better']}",
                     "—" if r["median_ratio"] is None else f"{r['median_ratio']:.4f}",
                     "—" if r["statistic"] is None else f"{r['statistic']:.1f}", _p(r["p"]), _p(r["p_holm"]),
                     r["verdict"]] for r in pw]
            parts += [_table(["A vs B", "Worlds", "A shorter / tie / B shorter", "Median ratio A/B",
                              "Wilcoxon W", "p", "p (Holm)", "Verdict"], prow), ""]
        prof = profile(t, PROFILE_TAUS)
        if prof["n"]:
            parts += [f"Performance profile over {prof['n']} worlds (fraction of worlds within tau of the best):",
                      "", _table(["Planner"] + [f"tau = {tau:g}" for tau in PROFILE_TAUS],
                                 [[f"`{lab}`"] + [f"{v:.2f}" for v in prof["rho"][lab]] for lab in t.labels]), ""]
    if fam.get("figure") and any(Path(f).name == fam["figure"] for f in meta.get("figures") or ()):
        parts += [f"![performance profiles]({fam['figure']})", ""]
    return "\n".join(parts)


def worlds_csv(meta, records) -> str:
    """One row per (family world, stage, planner): runs, successes, score, best run, relative length."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["family", "world_index", "world", "scenario_hash", "stage", "label", "runs", "succeeded",
                "score_m", "best_run_m", "world_best_m", "relative_length"])

    def num(x):
        return "" if x is None or np.isnan(x) else ("inf" if np.isinf(x) else f"{x:.3f}")

    from .stats import family_tables

    for fam in meta.get("families") or ():
        idx = {w_["sha256"]: w_["index"] for w_ in fam["worlds"]}
        for t in family_tables(meta, records, fam):
            rel = t.relative()
            wb = t.world_best
            for i, sha in enumerate(t.worlds):
                for j, lab in enumerate(t.labels):
                    if t.runs[i, j] == 0:
                        continue
                    w.writerow([fam["name"], idx[sha], t.names[i], sha, t.stage, lab, int(t.runs[i, j]),
                                int(t.ok[i, j]), num(t.score[i, j]), num(t.best_run[i, j]), num(wb[i]),
                                "" if np.isnan(rel[i, j]) else ("inf" if np.isinf(rel[i, j]) else
                                                                f"{rel[i, j]:.6f}")])
    return buf.getvalue()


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
    if meta.get("families"):
        write_text_atomic(out / "worlds.csv", worlds_csv(meta, records))
    write_json_atomic(out / "results.json", jsonable({"meta": meta, "runs": records}))
    text = summary_markdown(meta, records, scenarios)
    write_text_atomic(out / "summary.md", text)
    print(text)
