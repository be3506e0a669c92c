"""PNG figures of a benchmark (matplotlib, Agg backend).

Per scenario:

* ``<name>_convergence.png`` — best-so-far length per iteration of the four ACO
  variants: median over seeds and the inter-quartile band (the paper's
  convergence curves);
* ``<name>_paths.png`` — a 3D view and a top view over the terrain (contours;
  a DEM world's relief hillshaded as well) with the paths of one seed index:
  each planner's raw path (the OMPL reference planners' dashed), the spline of
  aco-proposed and its refined trajectory;
* ``<name>_profiles.png`` — the altitude profile of refined trajectories
  (:func:`acoplan.plots.altitude_profile`: terrain below, clearance band,
  ceiling) and speed and curvature along the refined trajectories against the
  limits v_max and 1/R_min.

The seed index drawn is the one of aco-proposed's median-length run among the
indices every seeded planner ran (:func:`chosen_seed`), named with its seed in
the titles. A planner has one colour in every figure
(:func:`acoplan.plots.planner_color`); its stage shows in the line (raw thin,
spline dash-dot, refined thick). Legends sit outside the axes, on the right.

Per world family (``python -m benchmarks.run FAMILY.toml --worlds A:B``), instead of
three figures per generated world:

* ``<family>_performance_profiles.png`` — Dolan–Moré performance profiles
  (benchmarks.stats.profile), one panel per stage: the fraction of worlds on
  which a planner's length (median over its seeds, failures infinite) is within
  a factor tau of the best planner's there.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from acoplan.plots import (GOAL_COLOR, START_COLOR, altitude_profile, legend_outside, line_style,
                           start_goal_handles)

from .common import ACO_PLANNERS, curve_kinematics, is_deterministic, is_reference

__all__ = ["make_all", "chosen_seed"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", s)


def _curves(runs, planner):
    out = []
    for r in runs:
        if r["stage"] == "raw" and r["planner"] == planner and r.get("history"):
            out.append([np.nan if h.get("best_so_far_m") is None else h["best_so_far_m"] for h in r["history"]])
    return out


def convergence(ax, runs):
    drawn = 0
    for p in ACO_PLANNERS:
        curves = _curves(runs, p)
        if not curves:
            continue
        n = max(len(c) for c in curves)
        a = np.full((len(curves), n), np.nan)
        for i, c in enumerate(curves):
            a[i, :len(c)] = c
            a[i, len(c):] = c[-1] if c else np.nan
        x = np.arange(1, n + 1)
        with np.errstate(all="ignore"):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                med = np.nanmedian(a, axis=0)
                q1, q3 = np.nanpercentile(a, [25, 75], axis=0)
        if not np.isfinite(med).any():
            continue
        line, = ax.plot(x, med, label=f"{p} (n={len(curves)})", **line_style(p))
        ax.fill_between(x, q1, q3, color=line.get_color(), alpha=0.2, linewidth=0)
        drawn += 1
    ax.set_xlabel("iteration")
    ax.set_ylabel("best-so-far path length (m)")
    ax.grid(True, alpha=0.3)
    if drawn:
        legend_outside(ax)
    else:
        ax.text(0.5, 0.5, "no ACO run found a path", transform=ax.transAxes, ha="center")
    return drawn


def _terrain_grid(sc, n=80):
    xs = np.linspace(0, sc.world.size_m[0], n)
    ys = np.linspace(0, sc.world.size_m[1], n)
    return xs, ys, sc.terrain.height_grid(xs, ys)  # (nx, ny)


def _relief_n(sc, cap: int = 400) -> int:
    """Grid nodes per side that resolve the relief: a DEM's posts (two nodes per post spacing),
    at most ``cap``; a peak world's smooth hills need no more than the old 80."""
    if not getattr(sc, "is_dem", False):
        return 80
    try:
        feature = float(sc.terrain.feature_m)
    except (AttributeError, NotImplementedError, TypeError, ValueError):
        return 160
    side = float(max(sc.world.size_m[0], sc.world.size_m[1]))
    return int(np.clip(2.0 * side / max(feature, 1e-9) + 1, 80, cap))


def chosen_seed(runs) -> tuple[int, str]:
    """(seed index, why) of the runs the path and profile figures draw.

    aco-proposed's median-length successful run (the first ACO variant with runs, if it has
    none) among the seed indices every seeded planner ran, so each planner has a run there;
    0 when there is nothing to choose from. The median, not the best: a representative run.
    """
    idx_by = {}
    for r in runs:
        if r["stage"] == "raw" and not is_deterministic(r["planner"]):
            idx_by.setdefault(r["label"], set()).add(r.get("seed_index"))
    common = set.intersection(*idx_by.values()) if idx_by else set()
    for p in ("aco-proposed",) + tuple(q for q in ACO_PLANNERS if q != "aco-proposed"):
        cand = sorted(((r["length_m"], r["seed_index"], r.get("seed")) for r in runs
                       if r["stage"] == "raw" and r["planner"] == p and r.get("seed_index") in common
                       and r.get("status") == "success" and r.get("length_m") is not None),
                      key=lambda c: (c[0], c[1]))
        if cand:
            length, idx, seed = cand[(len(cand) - 1) // 2]
            why = f"seed index {idx}" + (f" (seed {seed})" if seed is not None else "") + \
                f": {p}'s median-length run of {len(cand)}"
            return int(idx), why
    return 0, "seed index 0"


def _runs_at(runs, idx: int):
    """The runs drawn for seed index ``idx``: a deterministic planner's only run (index 0) too."""
    return [r for r in runs if r.get("seed_index") == idx
            or (idx != 0 and r.get("seed_index") == 0 and is_deterministic(r["planner"]))]


def _seed_paths(runs, idx: int = 0):
    """(label, path array) at seed index ``idx``: raw paths, spline(aco-proposed), refined(spline(aco-proposed))."""
    out = []
    for r in _runs_at(runs, idx):
        if not r.get("path_m"):
            continue
        lab = r["label"]
        if r["stage"] == "raw" or lab in ("spline(aco-proposed)", "refined(spline(aco-proposed))"):
            out.append((lab, np.asarray(r["path_m"], dtype=float)))
    return out


def _seed0_paths(runs):  # (the old name)
    return _seed_paths(runs, 0)


def _style(lab: str) -> dict:
    st = line_style(lab)
    if is_reference(lab):  # a user's anytime planner too, not only the ompl-* names
        st["linestyle"] = "--"
    return st


def paths_figure(fig, sc, runs, seed: tuple[int, str] | None = None):
    idx, why = seed if seed is not None else chosen_seed(runs)
    n = _relief_n(sc)
    xs, ys, H = _terrain_grid(sc, n)
    paths = _seed_paths(runs, idx)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    stride = max(1, n // 60)  # a 3D surface of more than ~60 x 60 facets only slows the drawing
    ax3.plot_surface(X, Y, H, cmap="terrain", alpha=0.45, linewidth=0, rstride=stride, cstride=stride)
    ax2 = fig.add_subplot(1, 2, 2)
    levels = 15
    if getattr(sc, "is_dem", False):
        # a DEM's relief is ridges and valleys finer than contour bands show: hillshade it
        from matplotlib import colormaps
        from matplotlib.colors import LightSource, Normalize

        norm = Normalize(float(H.min()), float(H.max()))
        dx = float(xs[1] - xs[0]) if len(xs) > 1 else 1.0
        rgb = LightSource(azdeg=315, altdeg=45).shade(H.T, cmap=colormaps["terrain"], norm=norm, blend_mode="soft",
                                                      vert_exag=1.0, dx=dx, dy=dx)
        ax2.imshow(rgb, origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]), interpolation="bilinear")
        cs = ax2.contour(xs, ys, H.T, levels=levels, colors="k", linewidths=0.3, alpha=0.45)
        import matplotlib.cm as cm

        fig.colorbar(cm.ScalarMappable(norm=norm, cmap="terrain"), ax=ax2, shrink=0.8, pad=0.02,
                     label="terrain height (m)")
    else:
        cs = ax2.contourf(xs, ys, H.T, levels=levels, cmap="terrain", alpha=0.8)
        ax2.contour(xs, ys, H.T, levels=levels, colors="k", linewidths=0.3, alpha=0.5)
        fig.colorbar(cs, ax=ax2, shrink=0.8, pad=0.02, label="terrain height (m)")
    handles = []
    for lab, p in paths:
        st = _style(lab)
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], label=lab, **st)
        h, = ax2.plot(p[:, 0], p[:, 1], label=lab, **st)
        handles.append(h)
    for ax in (ax3, ax2):
        z3 = ax is ax3
        ax.scatter([sc.start[0]], [sc.start[1]], *([[sc.start[2]]] if z3 else []), c=START_COLOR, marker="o", s=40,
                   edgecolors="k", linewidths=0.6, zorder=5, label="start")
        ax.scatter([sc.goal[0]], [sc.goal[1]], *([[sc.goal[2]]] if z3 else []), c=GOAL_COLOR, marker="*", s=110,
                   edgecolors="k", linewidths=0.6, zorder=5, label="goal")
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_zlim(0, sc.world.size_m[2])
    ax2.set_xlabel("x (m)")
    ax2.set_ylabel("y (m)")
    ax2.set_xlim(0, sc.world.size_m[0])
    ax2.set_ylim(0, sc.world.size_m[1])
    ax2.set_aspect("equal")
    ax2.set_title(f"top view, {why}", fontsize=10)
    ax3.set_title(f"{sc.name}: 3D view")
    # right of the colour bar: the legend lists every planner drawn, then start and goal
    legend_outside(ax2, handles + start_goal_handles(), bbox_to_anchor=(1.32, 1.0))
    return len(paths)


def _profile_labels(refined: list[str]) -> list[str]:
    """The few refined trajectories of the altitude panel (all of them would hide the terrain)."""
    astar = "refined(spline(astar))" if "refined(spline(astar))" in refined else "refined(astar)"
    pick = [lab for lab in ("refined(spline(aco-proposed))", astar, "refined(straight)") if lab in refined]
    return pick or refined[:3]


def profiles_figure(fig, sc, runs, seed: tuple[int, str] | None = None):
    idx, why = seed if seed is not None else chosen_seed(runs)
    v = sc.vehicle
    gs = fig.add_gridspec(2, 2, height_ratios=(1.0, 1.0))
    ax_alt = fig.add_subplot(gs[0, :])
    axs = [fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[1, 1])]
    n = 0
    drawn = {}
    for r in _runs_at(runs, idx):
        if r["stage"] != "refined" or not r.get("path_m") or not r.get("times_s"):
            continue
        if r.get("velocities_mps") is None or r.get("accelerations_mps2") is None:
            continue
        t = np.asarray(r["times_s"], dtype=float)
        kin = curve_kinematics(t, r["velocities_mps"], r["accelerations_mps2"])
        if len(t) != len(kin["speed_mps"]):
            continue
        lab = r["planner"] + ("" if r.get("feasible") else " (infeasible)")
        st = _style(r["planner"])  # the seed kind's style: refined(x) solid, refined(spline(x)) dash-dot
        st["linewidth"] = 1.0
        axs[0].plot(t, kin["speed_mps"], label=lab, **st)
        axs[1].plot(t, kin["curvature_per_m"], label=lab, **st)
        drawn.setdefault(r["label"], np.asarray(r["path_m"], dtype=float))
        n += 1
    axs[0].axhline(v.v_max_mps, color="k", linestyle="--", label=f"v_max = {v.v_max_mps:g} m/s")
    axs[1].axhline(1.0 / v.min_turn_radius_m, color="k", linestyle="--",
                   label=f"1/R_min = {1.0 / v.min_turn_radius_m:.3g} 1/m")
    axs[0].set_xlabel("time (s)")
    axs[0].set_ylabel("speed (m/s)")
    axs[1].set_xlabel("time (s)")
    axs[1].set_ylabel("curvature (1/m)")
    axs[0].set_title("refined trajectories: speed")
    axs[1].set_title("curvature |v×a|/|v|³")
    for ax in axs:
        ax.grid(True, alpha=0.3)
    # one legend for both panels (the same trajectories), then each panel's limit
    h0, l0 = axs[0].get_legend_handles_labels()
    h1, l1 = axs[1].get_legend_handles_labels()
    legend_outside(axs[1], h0 + h1[-1:], l0 + l1[-1:])
    if drawn:
        pick = _profile_labels(list(drawn))
        altitude_profile(sc, {lab: drawn[lab] for lab in pick}, ax=ax_alt)
        ax_alt.set_title(f"{sc.name}: altitude of refined trajectories, {why}", fontsize=10)
    else:
        ax_alt.text(0.5, 0.5, "no refined trajectory", transform=ax_alt.transAxes, ha="center")
        ax_alt.set_axis_off()
    return n


def performance_profiles(fig, tables, title: str = "") -> int:
    """One panel per :class:`benchmarks.stats.StageTable`: rho(tau) per label, log tau axis."""
    from .stats import profile

    tables = [t for t in tables if t.labels]
    if not tables:
        return 0
    axs = fig.subplots(1, len(tables), squeeze=False)[0]
    drawn = 0
    for ax, t in zip(axs, tables):
        prof = profile(t)
        taus = prof["taus"]
        for j, lab in enumerate(t.labels):
            rho = prof["rho"][lab]
            st = _style(lab)
            st["linewidth"] = 1.3
            ax.step(taus, rho, where="post", label=lab, **st)
            drawn += 1
        ax.set_xscale("log")
        right = max(float(taus[-1]), 1.01)
        ax.set_xlim(1.0, right)
        from matplotlib.ticker import FixedFormatter, FixedLocator, NullFormatter

        ticks, gap = [], np.log(right) / 10.0  # ticks at least a tenth of the axis apart
        for x in (1.0, 1.01, 1.02, 1.05, 1.1, 1.2, 1.5, 2.0, 3.0, 5.0, 10.0, 20.0, 50.0, 100.0):
            if x <= right and (not ticks or np.log(x) - np.log(ticks[-1]) >= gap):
                ticks.append(x)
        ax.xaxis.set_major_locator(FixedLocator(ticks))
        ax.xaxis.set_major_formatter(FixedFormatter([f"{x:g}" for x in ticks]))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("tau (length / best length on the world)")
        ax.set_ylabel("fraction of worlds within tau")
        ax.set_title(f"{t.stage} ({prof['n']} worlds)")
        ax.grid(True, which="both", alpha=0.3)
    legend_outside(axs[-1])  # the panels share their labels: one legend, right of the last
    if title:
        fig.suptitle(title)
    return drawn


def make_all(out: Path, meta: dict, records: list[dict], scenarios: dict) -> list[Path]:
    from .stats import family_tables

    plt = _plt()
    out = Path(out)
    files = []
    names_seen: dict[str, int] = {}
    fam_worlds = {w["sha256"] for fam in meta.get("families") or () for w in fam["worlds"]}
    for fam in meta.get("families") or ():
        tables = family_tables(meta, records, fam)
        if not tables:
            continue
        fig = plt.figure(figsize=(6.0 * len(tables), 4.8))
        performance_profiles(fig, tables, f"{fam['name']}: performance profiles over {len(fam['worlds'])} worlds")
        fig.tight_layout(rect=(0, 0, 1, 0.94))
        files.append(out / fam["figure"])
        fig.savefig(files[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)
    for ref in meta["scenarios"]:
        if ref["sha256"] in fam_worlds:  # generated worlds: the family's figures, not three per world
            continue
        sc = scenarios[ref["sha256"]]
        runs = [r for r in records if r["scenario_hash"] == ref["sha256"]]
        base = _slug(sc.name)
        if base in names_seen:  # two files with one scenario name
            names_seen[base] += 1
            base = f"{base}-{names_seen[base]}"
        else:
            names_seen[base] = 0
        if any(r["stage"] == "raw" and r["planner"] in ACO_PLANNERS for r in runs):
            fig, ax = plt.subplots(figsize=(9.5, 4.5))  # the legend takes the right
            convergence(ax, runs)
            ax.set_title(f"{sc.name}: ACO convergence (median and IQR over seeds)")
            fig.tight_layout()
            files.append(out / f"{base}_convergence.png")
            fig.savefig(files[-1], dpi=110, bbox_inches="tight")
            plt.close(fig)
        seed = chosen_seed(runs)
        fig = plt.figure(figsize=(14, 6))
        paths_figure(fig, sc, runs, seed)
        fig.tight_layout()
        files.append(out / f"{base}_paths.png")
        fig.savefig(files[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)
        if any(r["stage"] == "refined" and r.get("times_s") for r in runs):
            fig = plt.figure(figsize=(13, 8))
            profiles_figure(fig, sc, runs, seed)
            fig.tight_layout()
            files.append(out / f"{base}_profiles.png")
            fig.savefig(files[-1], dpi=110, bbox_inches="tight")
            plt.close(fig)
    return files
