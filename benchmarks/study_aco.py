"""The ant colony, read fairly: an ablation study of acoplan.aco and the choice of ``aco-best``.

::

    python -m benchmarks.study_aco simple complex             # the full study (a few minutes on 2 cores)
    python -m benchmarks.study_aco simple complex --quick     # a smoke run (fewer seeds and worlds)
    python -m benchmarks.study_aco simple --seeds 20 --out results/study_aco

Three parts, every colony run on the scenario's layered graph (30 ants x 100
iterations unless a variant says otherwise), every length divided by
``astar-layered``'s (the optimum of that graph, so 1.000 is the best any
colony can do):

1. **Ablation** on the named scenarios (default simple and complex), each
   variant with ``--seeds`` seeds (>= 10): under both readings of theta
   (Eq.8 as printed, and the heading reading), the paper's own chain
   (traditional -> + heuristic -> + evaporation -> + local update), each of the
   paper's parts switched off in aco-proposed, the other readings of the
   schedule, each standard ACS / MMAS rule and the tube step switched on in
   aco-proposed, and each component of aco-best switched back off. Every
   change is compared with its base by a paired Wilcoxon signed-rank test
   (``scipy.stats.wilcoxon``, two-sided, pairs = seeds).
2. **Selection of aco-best** on generated worlds only (:func:`generate_world`,
   never simple or complex), :func:`select_best`: forward selection of the
   colony's rules from aco-proposed (each round tries every option not yet
   taken, one per group: theta reading, schedule, evaporation, local update,
   q0, deposit rule, tau bounds, and keeps the one with the lowest mean
   length ratio, ties to the option listed first in :data:`OPTION_GROUPS`, if
   it beats the current colony by a one-sided paired Wilcoxon test at
   p < 0.05 and its CPU time stays within 2x aco-proposed's,
   :func:`paired_time_ratio`; it stops when no option does), then the tube
   radius on top of that colony by the same two conditions, then the rules
   again. The time limit makes the choice machine-dependent where an
   option's cost is near it.
3. **Report** of aco-best and the named configurations on the named scenarios
   and on held-out generated worlds (other seeds of the generator, not used in
   the selection).

Outputs (``--out``, default ``results/study_aco/``): ``study_aco.md`` (the
tables), ``study_aco.json`` (every run), ``study_aco.png`` (length ratio and
optimal iteration of the ablation), copied to ``docs/figures/aco_study.png``
(``--no-docs-figure`` skips the copy).

Times are the colony kernel's CPU seconds (``run_aco``'s ``kernel_cpu_s``,
so that other users of a shared machine do not enter them; the wall time is
kept in the JSON as ``wall_s``), after warm-up runs per world and theta
reading (numba compilation and most of the lazy log(eta) cache excluded; the
study keeps every world's caches). Time ratios against aco-proposed are
measured with the two runs back to back (:func:`paired_time_ratio`).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

__all__ = ["generate_world", "generated_worlds", "OPTION_GROUPS", "RULE_GROUPS", "select_best", "forward_selection",
           "paired_test", "main"]

ROOT = Path(__file__).resolve().parents[1]
WORLD_M = (10000.0, 10000.0, 2000.0)
#: generator seeds of the worlds aco-best is chosen on, and of the held-out worlds
TUNE_SEEDS_FROM = 1000
HOLDOUT_SEEDS_FROM = 5000


# ----------------------------------------------------------------------------- generated worlds
def generate_world(seed: int) -> dict:
    """A peak world like ``data/scenarios/*.toml``, drawn from ``numpy.random.default_rng(seed)``: a scenario dict.

    10 km x 10 km x 2 km, 100 m cells, clearance 50 m. Start and goal 200-700 m
    from opposite corners (which pair of corners is drawn), at 150-350 m.
    10-30 Gaussian peaks, heights 600-1900 m, widths 400-1200 m; 60 % of them
    in a band around the start-goal diagonal (perpendicular offset N(0, 1.8 km)),
    the rest uniform; a peak is redrawn when its centre lies within 1.5 km of
    start or goal or 700 m of another centre, or when the summed terrain on
    the 100 m grid would exceed 1950 m. Values rounded to 10 m. The dict is
    not validated: :func:`generated_worlds` passes it to
    :meth:`acoplan.Scenario.from_dict` and skips the ones it rejects.
    """
    rng = np.random.default_rng(seed)
    L, H = WORLD_M[0], WORLD_M[2]
    corner = np.array([[0, 0], [1, 0], [1, 1], [0, 1]])[rng.integers(4)]
    s_xy = np.where(corner == 0, rng.uniform(200, 700, 2), L - rng.uniform(200, 700, 2))
    g_xy = np.where(corner == 1, rng.uniform(200, 700, 2), L - rng.uniform(200, 700, 2))
    n = int(rng.integers(10, 31))
    xs = np.arange(0.0, L + 1.0, 100.0)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    Z = np.zeros_like(X)
    d = g_xy - s_xy
    perp = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    peaks: list[dict] = []
    tries = 0
    while len(peaks) < n and tries < 5000:
        tries += 1
        if rng.random() < 0.6:
            x, y = s_xy + rng.uniform(0.12, 0.88) * d + rng.normal(0.0, 1800.0) * perp
        else:
            x, y = rng.uniform(300.0, L - 300.0, 2)
        h, sx, sy = rng.uniform(600.0, 1900.0), rng.uniform(400.0, 1200.0), rng.uniform(400.0, 1200.0)
        if not (300.0 <= x <= L - 300.0 and 300.0 <= y <= L - 300.0):
            continue
        if min(math.hypot(x - s_xy[0], y - s_xy[1]), math.hypot(x - g_xy[0], y - g_xy[1])) < 1500.0:
            continue
        if any(math.hypot(x - p["x_m"], y - p["y_m"]) < 700.0 for p in peaks):
            continue
        z_new = Z + h * np.exp(-((X - x) / sx) ** 2 - ((Y - y) / sy) ** 2)
        if z_new.max() > 1950.0:
            continue
        Z = z_new
        peaks.append({"x_m": round(float(x), -1), "y_m": round(float(y), -1), "h_m": round(float(h), -1),
                      "sx_m": round(float(sx), -1), "sy_m": round(float(sy), -1)})
    z_s, z_g = rng.uniform(150.0, 350.0, 2)
    return {
        "name": f"gen-{seed}",
        "description": f"generated by benchmarks.study_aco.generate_world({seed}): {len(peaks)} peaks",
        "world": {"size_m": list(WORLD_M), "cell_m": 100.0},
        "terrain": {"base_m": 0.0, "peaks": peaks},
        "mission": {"start_m": [round(float(s_xy[0]), -1), round(float(s_xy[1]), -1), round(float(z_s), -1)],
                    "goal_m": [round(float(g_xy[0]), -1), round(float(g_xy[1]), -1), round(float(z_g), -1)],
                    "clearance_m": 50.0},
        "vehicle": {"v_max_mps": 20.0, "a_max_mps2": 4.0, "min_turn_radius_m": 200.0},
    }


@dataclass
class World:
    """A scenario with its layered graph and the reference length (astar-layered)."""

    name: str
    graph: object
    astar_m: float
    n_peaks: int = 0


def _world(sc) -> tuple[World | None, str]:
    """(World, "") or (None, why): "trivial" when the straight segment is free, "infeasible" when no path exists."""
    import acoplan

    g = acoplan.planning.graph_for(sc).get("layered")
    if g.direct_ok:
        return None, "trivial"
    ref = acoplan.plan(sc, "astar-layered")
    if not ref.success or len(g.start_nodes) == 0 or len(g.goal_nodes) == 0:
        return None, "infeasible"
    return World(sc.name, g, float(ref.length_m), len(sc.terrain.peaks) if hasattr(sc.terrain, "peaks") else 0), ""


def generated_worlds(count: int, first_seed: int, log=print) -> tuple[list[World], dict]:
    """The first ``count`` usable generated worlds from generator seed ``first_seed`` on, and the skip counts.

    Skipped: ``invalid`` (Scenario.from_dict rejects the start or goal, e.g. too
    close to the terrain), ``trivial`` (the straight segment is free) and
    ``infeasible`` (no path on the layered graph).
    """
    from acoplan import Scenario, ScenarioError

    worlds: list[World] = []
    skipped = {"invalid": 0, "trivial": 0, "infeasible": 0}
    seed = first_seed
    while len(worlds) < count:
        if seed - first_seed > 20 * count + 20:
            raise RuntimeError(f"too few usable generated worlds from seed {first_seed} ({skipped})")
        try:
            sc = Scenario.from_dict(generate_world(seed), source=f"generate_world({seed})")
        except ScenarioError:
            skipped["invalid"] += 1
            seed += 1
            continue
        w, why = _world(sc)
        if w is None:
            skipped[why] += 1
        else:
            worlds.append(w)
        seed += 1
    log(f"  generated worlds from seed {first_seed}: {len(worlds)} used, skipped {skipped}")
    return worlds, skipped


# ----------------------------------------------------------------------------- runs
@dataclass
class Runner:
    """Runs configs on worlds, memoised by (world, config without its name, seed)."""

    memo: dict = field(default_factory=dict)
    warm: set = field(default_factory=set)
    runs: int = 0

    def run(self, world: World, cfg, seed: int) -> dict:
        from acoplan import aco

        key = (world.name, dataclasses.replace(cfg, name="-"), seed)
        if key in self.memo:
            return self.memo[key]
        wk = (world.name, aco.theta_mode_for(cfg, "layered"), cfg.improved_heuristic)
        if wk not in self.warm:  # compile, and fill most of the lazy log(eta) cache outside the timings
            for q0 in (0.0, 0.9):
                aco.run_aco(world.graph, dataclasses.replace(cfg, q0=q0, tube_radius=1), 12345)
            self.warm.add(wk)
        r = aco.run_aco(world.graph, cfg, seed)
        cpu = r["kernel_cpu_s"]
        it = aco._optimal_iteration(r["best_so_far"])
        rec = {"ratio": r["length_m"] / world.astar_m, "iteration": it, "time_s": cpu, "wall_s": r["kernel_s"],
               "tube_gain_m": float(r["tube_gain"].sum()), "tube_improved": int(np.count_nonzero(r["tube_gain"])),
               "length_m": r["length_m"]}
        self.memo[key] = rec
        self.runs += 1
        return rec

    def many(self, worlds, cfg, seeds) -> list[dict]:
        return [self.run(w, cfg, s) for w in worlds for s in seeds]


def paired_test(a, b, alternative: str = "two-sided") -> float:
    """Wilcoxon signed-rank p-value of the pairs (a_i, b_i); 1.0 when every pair is equal."""
    from scipy.stats import wilcoxon

    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if len(a) == 0 or np.all(a == b):
        return 1.0
    return float(wilcoxon(a, b, alternative=alternative).pvalue)


# ----------------------------------------------------------------------------- variants
def _v(base, **changes):
    return dataclasses.replace(base, **changes)


def _theta_base(theta: str):
    from acoplan import aco

    return aco.PROPOSED if theta == "printed" else aco.PROPOSED_HEADING


#: the options of the forward selection, by group (at most one per group); values are ACOConfig changes
OPTION_GROUPS: dict[str, dict[str, dict]] = {
    "theta": {"heading": {"theta_mode": "heading"}},
    "schedule": {"prose": {"schedule": "prose"}, "ranges": {"schedule": "ranges"},
                 "fixed 2/9": {"dynamic_factors": False, "alpha": 2.0, "beta": 9.0}},
    "evaporation": {"constant rho": {"normal_evaporation": False}},
    "local update": {"no local update": {"local_update": False}},
    "q0": {"q0 0.5": {"q0": 0.5}, "q0 0.9": {"q0": 0.9}},
    "deposit": {"iteration-best": {"deposit_rule": "iteration-best"},
                "best-so-far": {"deposit_rule": "best-so-far"}, "mmas": {"deposit_rule": "mmas"}},
    "bounds": {"tau bounds": {"tau_bounds": True}},
    "tube": {f"tube {r}": {"tube_radius": r} for r in (2, 3, 5, 7, 10)},
}


def ablation_variants(theta: str, best) -> list[tuple[str, object, str | None, str]]:
    """(label, config, base label, section) of the ablation under one theta reading."""
    from acoplan import aco

    t = {"theta_mode": theta}
    P = _theta_base(theta)
    H = _v(aco.HEURISTIC, **t)
    HE = _v(aco.HEURISTIC_EVAPORATION, **t)
    rows = [
        ("aco-traditional", aco.TRADITIONAL, None, "paper's chain"),
        ("aco-heuristic", H, "aco-traditional", "paper's chain"),
        ("aco-heuristic-evaporation", HE, "aco-heuristic", "paper's chain"),
        ("aco-proposed", P, "aco-heuristic-evaporation", "paper's chain"),
        ("proposed - dynamic factors (alpha 1, beta 2)", _v(P, dynamic_factors=False), "aco-proposed",
         "paper's parts off"),
        ("proposed - normal evaporation (rho 0.1)", _v(P, normal_evaporation=False), "aco-proposed",
         "paper's parts off"),
        ("proposed, schedule prose", _v(P, schedule="prose"), "aco-proposed", "schedule readings"),
        ("proposed, schedule ranges", _v(P, schedule="ranges"), "aco-proposed", "schedule readings"),
        ("proposed, fixed alpha 2, beta 9", _v(P, dynamic_factors=False, alpha=2.0, beta=9.0), "aco-proposed",
         "schedule readings"),
        ("proposed + q0 0.9", _v(P, q0=0.9), "aco-proposed", "standard rules on"),
        ("proposed + iteration-best deposit", _v(P, deposit_rule="iteration-best"), "aco-proposed",
         "standard rules on"),
        ("proposed + best-so-far deposit", _v(P, deposit_rule="best-so-far"), "aco-proposed", "standard rules on"),
        ("proposed + MMAS deposit + tau bounds", _v(P, deposit_rule="mmas", tau_bounds=True), "aco-proposed",
         "standard rules on"),
        ("proposed + q0 0.9 + best-so-far (ACS)", _v(P, q0=0.9, deposit_rule="best-so-far"), "aco-proposed",
         "standard rules on"),
        ("proposed + tube 3", _v(P, tube_radius=3), "aco-proposed", "tube step"),
    ]
    B = _v(best, **t)
    rows.append(("aco-best", B, "aco-proposed", "aco-best"))
    default = aco.PROPOSED
    for f in dataclasses.fields(best):
        if f.name in ("name", "theta_mode"):
            continue
        if getattr(best, f.name) != getattr(default, f.name):
            label = f"aco-best, {f.name} = {getattr(default, f.name)!r} (aco-proposed's)"
            rows.append((label, _v(B, **{f.name: getattr(default, f.name)}), "aco-best",
                         "tube step" if f.name == "tube_radius" else "aco-best"))
    return rows


# ----------------------------------------------------------------------------- selection
def _summary(recs) -> dict:
    r = np.array([x["ratio"] for x in recs])
    it = [x["iteration"] for x in recs if x["iteration"] is not None]
    return {"mean": float(r.mean()), "median": float(np.median(r)), "q25": float(np.quantile(r, 0.25)),
            "q75": float(np.quantile(r, 0.75)), "max": float(r.max()),
            "iteration": float(np.median(it)) if it else float("nan"),
            "time_s": float(np.median([x["time_s"] for x in recs]))}


def _cpu_time(world: World, cfg, seed: int) -> float:
    from acoplan import aco

    return aco.run_aco(world.graph, cfg, seed)["kernel_cpu_s"]


def paired_time_ratio(worlds, cfg, ref_cfg, seeds=(0,), repeats: int = 1) -> float:
    """Median over (world, seed) of the CPU-time ratio cfg / ref_cfg, the two timed back to back.

    Each repeat times ref, cfg, ref and takes cfg's time over the mean of the two
    ref times; the ratio of a (world, seed) is the median over ``repeats``. A
    shared machine's load drifts over minutes, and timing the two together
    cancels the drift that timing them in different phases of the study would
    not; the ref on both sides cancels the order. (Both were warmed up before.)
    """
    out = []
    for w in worlds:
        for s in seeds:
            r = []
            for _ in range(repeats):
                t1 = _cpu_time(w, ref_cfg, s)
                tc = _cpu_time(w, cfg, s)
                t2 = _cpu_time(w, ref_cfg, s)
                r.append(2.0 * tc / (t1 + t2))
            out.append(float(np.median(r)))
    return float(np.median(out))


#: the groups of the colony's rules (stage 1 and 3 of :func:`select_best`); the tube is chosen on top of them
RULE_GROUPS = tuple(g for g in OPTION_GROUPS if g != "tube")


def select_best(runner, worlds, seeds, log=print, p_max: float = 0.05, max_time_ratio: float = 2.0):
    """The choice of aco-best on ``worlds``: (config, steps).

    1. forward selection of the colony's rules (:data:`RULE_GROUPS`) from aco-proposed;
    2. the tube radius on top of that colony: the lowest mean ratio among the radii that beat it
       (one-sided paired Wilcoxon, p < p_max) within the time limit (ties: the smaller radius);
    3. forward selection of the rules again from there (a rule may pay off only with the tube).

    The local improvement step is chosen last because its cost depends on the colony under it: the DP
    reuses its result while the iteration's best ant repeats, so on a colony that has not converged a
    radius costs several times what it costs on one that has, and costing it there (as a single
    forward selection over every group does in its first round) rules out radii the final colony
    affords. Every step's limit is the time of the candidate colony against aco-proposed's.
    """
    cur, steps = forward_selection(runner, worlds, seeds, log, p_max, max_time_ratio, groups=RULE_GROUPS)
    cur, tube = forward_selection(runner, worlds, seeds, log, p_max, max_time_ratio, groups=("tube",), start=cur,
                                  first_round=steps[-1]["round"] + 1, stage="tube", max_rounds=1)
    steps += tube[1:]
    if not steps[-1]["accepted"]:
        return cur, steps
    cur, more = forward_selection(runner, worlds, seeds, log, p_max, max_time_ratio, groups=RULE_GROUPS,
                                  start=cur, first_round=steps[-1]["round"] + 1)
    return cur, steps + more[1:]


def forward_selection(runner, worlds, seeds, log=print, p_max: float = 0.05, max_time_ratio: float = 2.0,
                      groups=None, start=None, first_round: int = 1, stage: str | None = None,
                      max_rounds: int | None = None):
    """Forward selection of options (:data:`OPTION_GROUPS`, or only ``groups``) from aco-proposed (or
    ``start``) on ``worlds``, at most ``max_rounds`` rounds: (config, steps); steps[0] is the starting
    colony, every step is labelled ``stage``."""
    from acoplan import aco

    ref = aco.PROPOSED
    cur = dataclasses.replace(aco.PROPOSED if start is None else start, name="aco-best")
    cur_recs = runner.many(worlds, cur, seeds)
    taken: dict[str, str] = {}
    if stage is None:
        stage = "rules" if groups is not None else "all"
    steps = [{"round": first_round - 1, "stage": stage, "option": "aco-proposed" if start is None else "start",
              **_summary(cur_recs), "p": None, "time_ratio": 1.0, "accepted": True, "candidates": []}]
    if start is None:
        log(f"  round 0: aco-proposed  mean {steps[0]['mean']:.4f}  median {steps[0]['median']:.4f}")
    rnd = first_round - 1
    while True:
        rnd += 1
        cands = []
        order = 0
        for group, options in OPTION_GROUPS.items():
            if groups is not None and group not in groups:
                continue
            for label, changes in options.items():
                order += 1
                if taken.get(group) == label:
                    continue
                cfg = dataclasses.replace(cur, **changes)
                if cfg == cur:
                    continue
                recs = runner.many(worlds, cfg, seeds)
                s = _summary(recs)
                p = paired_test([x["ratio"] for x in recs], [x["ratio"] for x in cur_recs], "less")
                # the time limit only matters for a candidate that would be taken: time those alone
                better = p < p_max and s["mean"] < _summary(cur_recs)["mean"]
                tr = paired_time_ratio(worlds[:5], cfg, ref, seeds[:1]) if better else float("nan")
                if abs(tr - max_time_ratio) <= 0.15 * max_time_ratio:  # near the limit: time it more precisely
                    tr = paired_time_ratio(worlds, cfg, ref, seeds[:1], repeats=2)
                cands.append({"group": group, "option": label, "cfg": cfg, "recs": recs, "p": p,
                              "time_ratio": tr, "order": order, **s})
        ok = [c for c in cands if c["p"] < p_max and c["time_ratio"] <= max_time_ratio
              and c["mean"] < _summary(cur_recs)["mean"]]
        table = [{k: c[k] for k in ("group", "option", "mean", "median", "max", "iteration", "p", "time_ratio")}
                 for c in sorted(cands, key=lambda c: c["mean"])]
        if not ok:
            steps.append({"round": rnd, "stage": stage, "option": None, "accepted": False, "candidates": table})
            log(f"  round {rnd}: no option improves significantly within the time limit; stop")
            break
        # equal means (e.g. two deposit rules that give the same colony) go to the option listed first, not
        # to the one a noisy clock happened to time faster
        m_best = min(c["mean"] for c in ok)
        win = min((c for c in ok if c["mean"] <= m_best + 1e-12), key=lambda c: c["order"])
        cur, cur_recs = win["cfg"], win["recs"]
        taken[win["group"]] = win["option"]
        steps.append({"round": rnd, "stage": stage, "option": f"{win['group']}: {win['option']}", "accepted": True,
                      "candidates": table, **{k: win[k] for k in ("mean", "median", "q25", "q75", "max",
                                                                     "iteration", "time_s", "p", "time_ratio")}})
        log(f"  round {rnd}: + {win['group']}: {win['option']}  mean {win['mean']:.4f}  median {win['median']:.4f}"
            f"  p {win['p']:.2g}  time x{win['time_ratio']:.2f}")
        if max_rounds is not None and rnd - first_round + 1 >= max_rounds:
            break
    return cur, steps


def config_changes(cfg) -> dict:
    """The fields in which a config differs from aco-proposed (name excluded)."""
    from acoplan import aco

    return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)
            if f.name != "name" and getattr(cfg, f.name) != getattr(aco.PROPOSED, f.name)}


# ----------------------------------------------------------------------------- output
def _fmt_p(p):
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return ""
    return f"{p:.3f}" if p >= 0.001 else f"{p:.0e}"


def _md_table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def figure(ablation: dict, scenarios: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    labels = [lab for lab, *_ in ablation["rows"]["printed"]]
    n = len(labels)
    fig, axes = plt.subplots(1, 2 * len(scenarios), figsize=(5.2 * 2 * len(scenarios), 0.36 * n + 1.6),
                             sharey=True, squeeze=False)
    colors = {"printed": "#1f77b4", "heading": "#d62728"}
    for si, scen in enumerate(scenarios):
        axr, axi = axes[0, 2 * si], axes[0, 2 * si + 1]
        for ti, theta in enumerate(("printed", "heading")):
            ys = np.arange(n) + (ti - 0.5) * 0.3
            for y, lab in zip(ys, labels):
                recs = ablation["runs"][theta][lab][scen]
                r = np.array([x["ratio"] for x in recs])
                it = np.array([x["iteration"] for x in recs if x["iteration"] is not None])
                q = np.quantile(r, [0.25, 0.5, 0.75])
                axr.plot([q[0], q[2]], [y, y], color=colors[theta], lw=2, alpha=0.6)
                axr.plot(q[1], y, "o", color=colors[theta], ms=4, label=f"theta {theta}" if y == ys[0] else None)
                if len(it):
                    qi = np.quantile(it, [0.25, 0.5, 0.75])
                    axi.plot([qi[0], qi[2]], [y, y], color=colors[theta], lw=2, alpha=0.6)
                    axi.plot(qi[1], y, "o", color=colors[theta], ms=4)
        axr.axvline(1.0, color="k", lw=0.8)
        axr.axvline(1.015, color="0.5", lw=0.8, ls="--")
        axr.set_title(f"{scen}: length / astar-layered")
        axi.set_title(f"{scen}: optimal iteration")
        axr.set_xlabel("median and quartiles over seeds")
        axi.set_xlabel("iteration (1-based)")
        axr.grid(axis="x", alpha=0.3)
        axi.grid(axis="x", alpha=0.3)
        if si == 0:
            axr.legend(loc="lower right", fontsize=8)
    axes[0, 0].set_yticks(np.arange(n))
    axes[0, 0].set_yticklabels(labels, fontsize=8)
    axes[0, 0].invert_yaxis()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return _jsonable(dataclasses.asdict(x))
    return x


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.study_aco", description=__doc__.split("\n\n")[0])
    p.add_argument("scenarios", nargs="*", default=["simple", "complex"], help="scenario names or .toml paths")
    p.add_argument("--seeds", type=int, default=10, help="seeds per variant in the ablation (default 10)")
    p.add_argument("--tune-worlds", type=int, default=20, help="generated worlds for choosing aco-best")
    p.add_argument("--tune-seeds", type=int, default=3, help="seeds per world in the selection")
    p.add_argument("--holdout-worlds", type=int, default=8, help="held-out generated worlds in the report")
    p.add_argument("--holdout-seeds", type=int, default=5, help="seeds per held-out world")
    p.add_argument("--out", default="results/study_aco", help="output directory (default results/study_aco)")
    p.add_argument("--no-docs-figure", action="store_true", help="do not copy the figure to docs/figures/")
    p.add_argument("--skip-selection", action="store_true",
                   help="use the stored acoplan.aco.BEST instead of re-running the selection")
    p.add_argument("--quick", action="store_true", help="smoke run: 3 seeds, 3 + 2 worlds, 2 seeds each")
    args = p.parse_args(argv)
    if args.quick:
        args.seeds, args.tune_worlds, args.tune_seeds, args.holdout_worlds, args.holdout_seeds = 3, 3, 2, 2, 2
    if args.seeds < 1 or args.tune_worlds < 1 or args.tune_seeds < 1:
        p.error("--seeds, --tune-worlds and --tune-seeds must be >= 1")

    import acoplan  # noqa: F401
    from acoplan import Scenario, ScenarioError, aco

    # keep every world's graph caches (log(eta), reachability) for the whole study: an evicted cache is
    # refilled inside the next run and would enter its time
    aco._CACHE_SIZE = max(aco._CACHE_SIZE, 4 * (len(args.scenarios) + args.tune_worlds + args.holdout_worlds))
    t_all = time.perf_counter()

    def log(msg):
        print(msg, flush=True)

    runner = Runner()
    named = []
    for s in args.scenarios:
        try:
            sc = Scenario.load(s)
        except (ScenarioError, FileNotFoundError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        w, why = _world(sc)
        if w is None:
            print(f"error: {s}: {'the straight segment is free' if why == 'trivial' else 'no path exists'}: "
                  f"nothing for a colony to do", file=sys.stderr)
            return 2
        named.append(w)
    scen_names = [w.name for w in named]
    seeds = list(range(args.seeds))

    # --- 2. selection on generated worlds
    log("selection of aco-best on generated worlds")
    tune, tune_skipped = generated_worlds(args.tune_worlds, TUNE_SEEDS_FROM, log)
    tune_seeds = list(range(args.tune_seeds))
    if args.skip_selection:
        chosen, steps = aco.BEST, []
    else:
        chosen, steps = select_best(runner, tune, tune_seeds, log)
    chosen_changes = config_changes(chosen)
    stored_changes = config_changes(aco.BEST)
    same_as_stored = chosen_changes == stored_changes
    if args.skip_selection:
        log(f"  skipped (--skip-selection): the stored aco.BEST is used: {stored_changes}")
    else:
        log(f"  chosen: {chosen_changes}" + ("" if same_as_stored else
                                              f"  (differs from the stored aco.BEST: {stored_changes})"))
    best = aco.BEST if same_as_stored else dataclasses.replace(chosen, name="aco-best")

    # --- 1. ablation on the named scenarios
    log(f"ablation on {', '.join(scen_names)}, {len(seeds)} seeds")
    ablation = {"rows": {}, "runs": {}}
    for theta in ("printed", "heading"):
        rows = ablation_variants(theta, best)
        ablation["rows"][theta] = rows
        ablation["runs"][theta] = {lab: {w.name: runner.many([w], cfg, seeds) for w in named}
                                   for lab, cfg, _, _ in rows}
    # --- 3. report
    log("report on the named scenarios and held-out generated worlds")
    hold, hold_skipped = generated_worlds(args.holdout_worlds, HOLDOUT_SEEDS_FROM, log)
    hold_seeds = list(range(args.holdout_seeds))
    report_cfgs = [aco.PLANNER_CONFIGS[n] for n in ("aco-traditional", "aco-heuristic", "aco-heuristic-evaporation",
                                            "aco-proposed", "aco-proposed-heading", "aco-proposed-ranges")]
    report_cfgs += [best, dataclasses.replace(best, name="aco-best without tube", tube_radius=0)]
    report = {}
    for cfg in report_cfgs:
        rec = {w.name: runner.many([w], cfg, seeds) for w in named}
        rec["tune"] = runner.many(tune, cfg, tune_seeds)
        rec["held-out"] = runner.many(hold, cfg, hold_seeds)
        report[cfg.name] = rec
    # times relative to aco-proposed, each config timed back to back with it (3 repeats, seed 0)
    time_worlds = {w.name: [w] for w in named}
    time_worlds["tune"] = tune[:3]
    time_worlds["held-out"] = hold[:3]
    time_ratio = {cfg.name: {col: paired_time_ratio(ws, cfg, aco.PROPOSED, (0,), 3) for col, ws in time_worlds.items()}
                  for cfg in report_cfgs}
    elapsed = time.perf_counter() - t_all
    log(f"{runner.runs} colony runs (and the timing runs) in {elapsed:.0f} s")

    # --- tables
    out = Path(args.out)
    md = [f"# ACO study (python -m benchmarks.study_aco {' '.join(args.scenarios)})", "",
          f"{len(seeds)} seeds per variant on {', '.join(scen_names)}; every colony 30 ants x 100 iterations on the "
          f"layered graph (k = 2); ratio = length / astar-layered "
          f"({', '.join(f'{w.name} {w.astar_m:.1f} m' for w in named)}); "
          f"it = optimal iteration; p = paired Wilcoxon signed-rank (two-sided, pairs = seeds) against the base; "
          f"time = median CPU seconds per run. {runner.runs} runs, {elapsed:.0f} s.", ""]
    md += ["## aco-best: forward selection on generated worlds", ""]
    if not args.skip_selection:
        md += [f"{len(tune)} generated worlds (generator seeds from {TUNE_SEEDS_FROM}; skipped {tune_skipped}), "
               f"{len(tune_seeds)} seeds each. Stage *rules*: each round tries every option of the colony's rules "
               f"not yet taken and keeps the lowest mean ratio if one-sided p < 0.05 against the current colony and "
               f"its CPU time <= 2x aco-proposed's (paired timing on the first 5 worlds, seed 0; on all of them, "
               f"twice, within 15 % of the limit); stage *tube*: the radius with the lowest mean ratio among those "
               f"that beat that colony under the same two conditions; then the rules again, from there.", ""]
    if steps:
        rows = []
        for st in steps:
            if st["accepted"]:
                rows.append([st["round"], st.get("stage", ""), st["option"], f"{st['mean']:.4f}",
                             f"{st['median']:.4f}", f"{st['max']:.4f}", f"{st['iteration']:.0f}", _fmt_p(st["p"]),
                             f"{st['time_ratio']:.2f}"])
            else:
                rows.append([st["round"], st.get("stage", ""), "(none accepted)", "", "", "", "", "", ""])
        md.append(_md_table(["round", "stage", "option taken", "mean ratio", "median", "max", "it", "p",
                             "time / proposed"], rows))
        md += ["", "Candidates of each round (mean ratio, one-sided p against the round's starting colony, and the "
                   "time ratio of those that improve significantly):", ""]
        for st in steps[1:]:
            cells = [f"{c['option']} {c['mean']:.4f} (p {_fmt_p(c['p'])}"
                     + ("" if math.isnan(c["time_ratio"]) else f", x{c['time_ratio']:.2f}") + ")"
                     for c in st["candidates"]]
            md.append(f"* round {st['round']}: " + "; ".join(cells))
    if args.skip_selection:
        # (no selection ran: the report must not read as if one had chosen it; an outside sweep)
        md += ["Not run (`--skip-selection`): the colony below is the stored `acoplan.aco.BEST`, "
               f"`{stored_changes}`.", ""]
    else:
        md += ["", f"Chosen: `{chosen_changes}`" + ("" if same_as_stored else
                                                   f" (the stored `acoplan.aco.BEST` is `{stored_changes}`: update "
                                                   f"it)"), ""]

    md += ["## Ablation", ""]
    for theta in ("printed", "heading"):
        md += [f"### theta {theta}", ""]
        header = ["variant", "base"]
        for sname in scen_names:
            header += [f"{sname} ratio (IQR)", "it", "p", "time"]
        rows = []
        for lab, cfg, base, section in ablation["rows"][theta]:
            row = [lab, base or ""]
            for sname in scen_names:
                recs = ablation["runs"][theta][lab][sname]
                s = _summary(recs)
                pv = None
                if base is not None:
                    brecs = ablation["runs"][theta][base][sname]
                    pv = paired_test([x["ratio"] for x in recs], [x["ratio"] for x in brecs])
                row += [f"{s['median']:.4f} ({s['q25']:.4f}-{s['q75']:.4f})", f"{s['iteration']:.0f}", _fmt_p(pv),
                        f"{s['time_s']:.3f}"]
            rows.append(row)
        md += [_md_table(header, rows), ""]
    md += ["## Report: named configurations", "",
           f"Median ratio (max) over seeds; tune = the {len(tune)} selection worlds x {len(tune_seeds)} seeds; "
           f"held-out = {len(hold)} other generated worlds (generator seeds from {HOLDOUT_SEEDS_FROM}; skipped "
           f"{hold_skipped}) x {len(hold_seeds)} seeds, never used in the selection; time = CPU time relative to "
           f"aco-proposed's, the two timed back to back (median of 3 alternations, seed 0; tune and held-out: their "
           f"first 3 worlds).", ""]
    header = ["config"]
    for col in scen_names + ["tune", "held-out"]:
        header += [f"{col} ratio (max)", "it", "time / proposed"]
    rows = []
    for name, rec in report.items():
        row = [name]
        for col in scen_names + ["tune", "held-out"]:
            s = _summary(rec[col])
            row += [f"{s['median']:.4f} ({s['max']:.4f})", f"{s['iteration']:.0f}", f"{time_ratio[name][col]:.2f}"]
        rows.append(row)
    md += [_md_table(header, rows), ""]
    if best.tube_radius > 0:
        imp = {col: np.median([x["tube_improved"] for x in report[best.name][col]])
               for col in scen_names + ["held-out"]}
        md += [f"Tube step in aco-best (radius {best.tube_radius}): median number of iterations (of "
               f"{best.n_iterations}) in which it shortened the iteration's best ant: " +
               ", ".join(f"{k} {v:.0f}" for k, v in imp.items()) +
               ". Its effect on the result: `aco-best` against `aco-best without tube` above, and the tube rows of "
               "the ablation.", ""]
    _write_atomic(out / "study_aco.md", "\n".join(md) + "\n")
    data = {"args": vars(args), "elapsed_s": elapsed, "chosen": chosen_changes, "stored_best": stored_changes,
            "selection": [{k: v for k, v in st.items()} for st in steps],
            "ablation": {theta: {lab: ablation["runs"][theta][lab] for lab, *_ in ablation["rows"][theta]}
                         for theta in ablation["rows"]},
            "report": report, "time_ratio": time_ratio, "worlds": {"named": {w.name: w.astar_m for w in named},
                                         "tune": {w.name: w.astar_m for w in tune},
                                         "held-out": {w.name: w.astar_m for w in hold}},
            "skipped": {"tune": tune_skipped, "held-out": hold_skipped}}
    _write_atomic(out / "study_aco.json", json.dumps(_jsonable(data), indent=1) + "\n")
    figure(ablation, scen_names, out / "study_aco.png")
    if not args.no_docs_figure:
        dst = ROOT / "docs" / "figures" / "aco_study.png"
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / "study_aco.png", dst)
    log(f"wrote {out / 'study_aco.md'}, {out / 'study_aco.json'}, {out / 'study_aco.png'}"
        + ("" if args.no_docs_figure else " and docs/figures/aco_study.png"))
    print("\n".join(md[md.index("## Report: named configurations"):]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
