"""Profiles along a path (matplotlib): altitude, clearance, speed.

::

    from acoplan import plots
    plots.altitude_profile(sc, {"astar": path, "refined": traj.positions_m})
    plots.clearance_profile(sc, path)
    plots.speed_profile(traj, sc.vehicle.v_max_mps, sc.vehicle.a_max_mps2)

Each function draws on ``ax`` (a new figure when None) and returns the axes.
Lines carry a ``gid`` naming what they are (``"path:astar"``, ``"terrain:astar"``,
``"ceiling:astar"``, ``"clearance:astar"``, ``"speed"``, ...), so a caller can find
them. The legend sits outside the axes, on the right (save with
``bbox_inches="tight"``). A planner keeps one colour in every figure
(:func:`planner_color`), which ``benchmarks.figures`` and ``trajopt.view`` use too.

This module never imports trajopt: a trajectory is anything with ``times_s``
and either a call ``traj(t, derivative)`` or ``velocities_mps`` /
``accelerations_mps2`` at those times.
"""

from __future__ import annotations

import zlib

import numpy as np

__all__ = ["planner_color", "base_planner", "stage_of", "line_style", "PLANNER_COLORS", "START_COLOR",
           "GOAL_COLOR", "VIOLATION_COLOR", "profile_samples", "altitude_profile", "clearance_profile", "speed_profile", "legend_outside",
           "start_goal_handles"]

#: One colour per planner, the same in every figure (tab10 for the colonies and A*, Dark2 /
#: Paired for the OMPL references, which are drawn dashed as well).
PLANNER_COLORS = {
    "aco-traditional": "#1f77b4",
    "aco-heuristic": "#ff7f0e",
    "aco-heuristic-evaporation": "#2ca02c",
    "aco-proposed": "#d62728",
    "aco-proposed-heading": "#9467bd",
    "aco-proposed-ranges": "#8c564b",
    "aco-best": "#e377c2",
    "astar": "#17becf",
    "astar-layered": "#bcbd22",
    "straight": "#7f7f7f",
    "ompl-rrtstar": "#1b9e77",
    "ompl-bitstar": "#7570b3",
    "ompl-informedrrtstar": "#e7298a",
    "ompl-sorrtstar": "#66a61e",
    "ompl-aorrtc": "#e6ab02",
    "ompl-rrtconnect": "#a6761d",
    "ompl-prmstar": "#666666",
    "ompl-fmt": "#1f78b4",
    "ompl-bfmt": "#fb9a99",
    "ompl": "#b15928",
}
# names outside the table (a plugin's planner, "path") hash into this palette: stable across runs
_SPARE = ("#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd", "#e6550d", "#31a354",
          "#756bb1", "#636363", "#9c9ede", "#cedb9c", "#e7cb94", "#e7969c", "#de9ed6")
START_COLOR = "#00a650"
GOAL_COLOR = "#ffc107"
VIOLATION_COLOR = "#e8000b"
_TERRAIN_COLOR = "#8b5a2b"
_BAND_COLOR = "#f4a460"
_CEILING_COLOR = "#6a3d9a"
_CEILING_DASH = (0, (4, 1, 1, 1, 1, 1))  # dash-dot-dot: unlike any stage's line
_LIMIT_COLOR = "k"


def base_planner(label: str) -> str:
    """The planner a label derives from: ``refined(spline(ompl-rrtstar@1s))`` -> ``ompl-rrtstar``."""
    lab = str(label).strip()
    while lab.endswith(")") and "(" in lab:
        lab = lab[lab.index("(") + 1:-1]
    lab = lab.split("@")[0].strip()
    return lab.split(" ")[0] if lab else lab


def planner_color(label: str) -> str:
    """The colour of a planner (or of a label derived from it: its spline, its refinement)."""
    base = base_planner(label)
    if base in PLANNER_COLORS:
        return PLANNER_COLORS[base]
    return _SPARE[zlib.crc32(base.encode("utf-8")) % len(_SPARE)]


def stage_of(label: str) -> str:
    """"refined", "spline" or "raw": the outermost wrapper of a label (``refined(spline(x))`` is refined)."""
    lab = str(label).strip()
    for stage in ("refined", "spline"):
        if lab.startswith(stage + "(") or lab == stage:
            return stage
    return "raw"


def line_style(label: str) -> dict:
    """Line keywords of a label: its planner's colour; the stage in the width and dash (raw thin,
    spline dash-dot, refined thick), an OMPL reference dashed."""
    stage = stage_of(label)
    ref = base_planner(label).startswith("ompl")
    style = {"color": planner_color(label)}
    if stage == "refined":
        style.update(linewidth=2.4, alpha=0.85, linestyle="--" if ref else "-")
    elif stage == "spline":
        style.update(linewidth=1.6, linestyle="-.")
    else:
        style.update(linewidth=1.2, linestyle="--" if ref else "-")
    return style


def legend_outside(ax, handles=None, labels=None, **kw):
    """The axes' legend to the right of it, outside (figures stay readable with many planners)."""
    opts = dict(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8, frameon=False)
    opts.update(kw)
    if handles is None:
        return ax.legend(**opts)
    return ax.legend(handles, labels if labels is not None else [h.get_label() for h in handles], **opts)


def start_goal_handles():
    """Legend handles of the start and goal markers (as every figure draws them)."""
    from matplotlib.lines import Line2D

    return [Line2D([], [], linestyle="none", marker="o", markersize=7, markerfacecolor=START_COLOR,
                   markeredgecolor="k", label="start"),
            Line2D([], [], linestyle="none", marker="*", markersize=11, markerfacecolor=GOAL_COLOR,
                   markeredgecolor="k", label="goal")]


def _axes(ax):
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, ax = plt.subplots(figsize=(9, 4))
    return ax


def _paths(paths) -> dict:
    """{name: (N, 3) array} from a dict, a single array, or a trajectory (``positions_m``)."""
    if isinstance(paths, dict):
        items = list(paths.items())
    else:
        items = [("path", paths)]
    out = {}
    for name, p in items:
        if hasattr(p, "positions_m"):
            p = p.positions_m
        a = np.asarray(p, dtype=float)
        if a.ndim != 2 or a.shape[1] != 3 or len(a) < 2:
            raise ValueError(f"paths[{name!r}] must be an (N, 3) array of at least 2 points, got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"paths[{name!r}] has non-finite points")
        out[str(name)] = a
    if not out:
        raise ValueError("paths is empty: give at least one (N, 3) path")
    return out


def profile_samples(path, spacing_m: float, max_samples: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """(distance flown s (K,), points (K, 3)): the polyline's vertices plus points at most
    ``spacing_m`` apart (wider when it would take more than ``max_samples``)."""
    p = np.asarray(path, dtype=float)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    total = float(seg.sum())
    spacing = max(float(spacing_m), total / max(1, max_samples - len(p)), 1e-9)
    out = [p[:1]]
    for a, b, L in zip(p[:-1], p[1:], seg):
        n = max(1, int(np.ceil(L / spacing)))
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + t * (b - a))
    q = np.vstack(out)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    return s, q


def _spacing(scenario, spacing_m):
    if spacing_m is not None:
        if not (float(spacing_m) > 0):
            raise ValueError(f"spacing_m must be positive, got {spacing_m!r}")
        return float(spacing_m)
    cell = np.asarray(scenario.world.cell_m, dtype=float)
    return float(min(cell[0], cell[1])) / 4.0


def _ceiling(scenario):
    v = getattr(getattr(scenario, "vehicle", None), "max_agl_m", None)
    return None if v is None else float(v)


def _mark_ends(ax, scenario, paths: dict, s_of, z_of):
    """Start and goal markers where the paths begin and end (once per distinct point)."""
    seen = set()
    for name, p in paths.items():
        for which, pt, color, marker, size in (("start", p[0], START_COLOR, "o", 40),
                                               ("goal", p[-1], GOAL_COLOR, "*", 110)):
            key = (which, round(float(s_of(name, which)), 3), round(float(z_of(name, which)), 3))
            if key in seen:
                continue
            seen.add(key)
            ax.scatter([s_of(name, which)], [z_of(name, which)], s=size, c=color, marker=marker,
                       edgecolors="k", linewidths=0.6, zorder=5, gid=f"{which}:{name}")


def altitude_profile(scenario, paths, ax=None, *, spacing_m: float | None = None, legend: bool = True):
    """Altitude against distance flown: each path's z, the terrain below it, the clearance band
    (terrain to terrain + clearance: the vertical least, since clearance is a Euclidean distance)
    and, when the vehicle has a ceiling ``max_agl_m``, terrain + that ceiling.

    ``paths``: {name: (N, 3)} or one (N, 3) array (or trajectory); ``spacing_m``: sample
    spacing along each path (default a quarter of the grid cell). Returns the axes; gids
    ``path:NAME``, ``terrain:NAME``, ``band:NAME``, ``ceiling:NAME``, ``top``.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    ps = _paths(paths)
    ax = _axes(ax)
    step = _spacing(scenario, spacing_m)
    ceiling = _ceiling(scenario)
    clr = float(scenario.clearance_m)
    single = len(ps) == 1
    handles = []
    ends = {}
    zmin, zmax = np.inf, -np.inf
    for name, p in ps.items():
        s, q = profile_samples(p, step)
        h = np.asarray(scenario.terrain.height(q[:, 0], q[:, 1]), dtype=float)
        zmin = min(zmin, float(h.min()))
        style = line_style(name) if name != "path" else {"color": "#1f3b73", "linewidth": 1.8}
        col = style["color"]
        tcol = _TERRAIN_COLOR if single else col
        ax.fill_between(s, h, h + clr, color=_BAND_COLOR if single else col, alpha=0.35 if single else 0.15,
                        linewidth=0, gid=f"band:{name}")
        ax.plot(s, h, color=tcol, linewidth=1.0, alpha=0.9, gid=f"terrain:{name}")
        if ceiling is not None:
            ax.plot(s, h + ceiling, color=_CEILING_COLOR if single else col, linestyle=_CEILING_DASH,
                    linewidth=0.9, gid=f"ceiling:{name}")
        ln, = ax.plot(s, q[:, 2], gid=f"path:{name}", label=name, **style)
        zmax = max(zmax, float(q[:, 2].max()), float(h.max()) + (ceiling or clr))
        handles.append(ln)
        ends[name] = (s, q, h)
    if single:  # the ground itself, filled down to just below its lowest point
        lo = zmin - 0.05 * max(1.0, ax.get_ylim()[1] - zmin)
        for name, (s, q, h) in ends.items():
            ax.fill_between(s, lo, h, color=_TERRAIN_COLOR, alpha=0.25, linewidth=0, gid=f"ground:{name}")
        ax.set_ylim(bottom=lo)
    top = float(scenario.world.size_m[2])
    show_top = top <= zmax + 0.25 * max(1.0, zmax - zmin)  # only when near the flight (else it squashes it)
    if show_top:
        ax.axhline(top, color="0.5", linestyle=":", linewidth=0.9, gid="top")
    _mark_ends(ax, scenario, ps, lambda n, w: ends[n][0][0 if w == "start" else -1],
               lambda n, w: ends[n][1][0 if w == "start" else -1, 2])
    if legend:
        style_h = [Line2D([], [], color=_TERRAIN_COLOR if single else "0.3", linewidth=1.0,
                        label="terrain below the path"),
                 Patch(facecolor=_BAND_COLOR if single else "0.6", alpha=0.5,
                       label=f"clearance band (terrain + {clr:g} m)")]
        if ceiling is not None:
            style_h.append(Line2D([], [], color=_CEILING_COLOR if single else "0.3", linestyle=_CEILING_DASH,
                                label=f"ceiling (terrain + {ceiling:g} m AGL)"))
        if show_top:
            style_h.append(Line2D([], [], color="0.5", linestyle=":", label=f"world top ({top:g} m)"))
        legend_outside(ax, handles + style_h + start_goal_handles())
    ax.set_xlabel("distance flown (m)")
    ax.set_ylabel("altitude z (m)")
    ax.grid(True, alpha=0.3)
    return ax


def clearance_profile(scenario, paths, ax=None, *, spacing_m: float | None = None, need_m: float | None = None,
                      legend: bool = True):
    """Certified clearance against distance flown, with the required clearance.

    The values are ``acoplan.collision.scenario_model(scenario).values(points, need_m)``:
    certified lower bounds of the distance to the terrain, exact wherever it is below
    ``need_m`` (default 4 x the clearance, so the plotted range near the limit is exact;
    above it a curve may be a looser bound; under the terrain deeper than ``need_m``, the
    vertical gap, also a lower bound). Points below the line are violations (marked).
    gids ``clearance:NAME``, ``required``, ``violations:NAME``.
    """
    from matplotlib.lines import Line2D

    from .collision import scenario_model

    ps = _paths(paths)
    ax = _axes(ax)
    step = _spacing(scenario, spacing_m)
    clr = float(scenario.clearance_m)
    need = 4.0 * clr if need_m is None else float(need_m)
    model = scenario_model(scenario)
    handles = []
    nbad = 0
    for name, p in ps.items():
        s, q = profile_samples(p, step)
        c = np.asarray(model.values(q, need), dtype=float)
        # under the terrain the search stops at `need`: deeper, the vertical gap (no higher than the signed
        # clearance there) keeps the curve a lower bound (it was floored at -need; an outside sweep)
        deep = c <= -need
        if deep.any():
            c[deep] = np.minimum(c[deep], scenario.terrain.vertical_gap(q[deep]))
        style = line_style(name) if name != "path" else {"color": "#1f3b73", "linewidth": 1.5}
        ln, = ax.plot(s, c, gid=f"clearance:{name}", label=name, **style)
        handles.append(ln)
        bad = c < clr
        if bad.any():
            nbad += int(bad.sum())
            ax.scatter(s[bad], c[bad], s=12, c="none", edgecolors=VIOLATION_COLOR, marker="o", zorder=5,
                       gid=f"violations:{name}")
    ax.axhline(clr, color=VIOLATION_COLOR, linestyle="--", linewidth=1.2, gid="required")
    lo, hi = ax.get_ylim()
    ax.set_ylim(min(lo, 0.0), min(hi, max(need * 1.05, clr * 1.5)) if hi > need else hi)
    ax.axhspan(min(lo, 0.0) - 1e6, clr, color=VIOLATION_COLOR, alpha=0.06, linewidth=0)
    if legend:
        style = [Line2D([], [], color=VIOLATION_COLOR, linestyle="--", label=f"required clearance {clr:g} m")]
        if nbad:
            style.append(Line2D([], [], linestyle="none", marker="o", markerfacecolor="none",
                                markeredgecolor=VIOLATION_COLOR, label=f"violations ({nbad} samples)"))
        legend_outside(ax, handles + style)
    ax.set_xlabel("distance flown (m)")
    ax.set_ylabel("certified clearance (m)")
    ax.grid(True, alpha=0.3)
    return ax


def _kinematics(trajectory, n_dense: int = 2000):
    """(t, velocity (K, 3), acceleration (K, 3)) of a trajectory duck-typed."""
    t = np.asarray(getattr(trajectory, "times_s"), dtype=float).ravel()
    if t.size < 2 or not np.isfinite(t).all():
        raise ValueError("trajectory has no time samples (times_s must be finite, at least two)")
    if callable(trajectory):
        # the flown curve, at the samples and densely between them (the acceleration of a
        # cubic Hermite is affine per piece: its extremes are at the sample times)
        tt = np.union1d(t, np.linspace(t[0], t[-1], n_dense))
        return tt, np.asarray(trajectory(tt, 1), dtype=float), np.asarray(trajectory(tt, 2), dtype=float)
    v = getattr(trajectory, "velocities_mps", None)
    a = getattr(trajectory, "accelerations_mps2", None)
    if v is None or a is None:
        raise ValueError("trajectory needs a call traj(t, derivative) or velocities_mps and accelerations_mps2")
    return t, np.asarray(v, dtype=float).reshape(-1, 3), np.asarray(a, dtype=float).reshape(-1, 3)


def speed_profile(trajectory, v_max_mps: float, a_max_mps2: float, ax=None, *, max_climb_mps: float | None = None,
                  max_sink_mps: float | None = None, label: str = "trajectory", legend: bool = True):
    """Speed, acceleration magnitude and vertical speed against time, with their limits.

    ``ax``: None (a new figure with two stacked panels), a pair of axes (speeds in m/s,
    acceleration in m/s^2) or one axes (acceleration then on a twin y axis). The vertical
    speed is drawn on the speed panel; its limits +max_climb_mps and -max_sink_mps (given
    as a positive sink rate) when given. Returns the list of axes; gids ``speed``,
    ``accel``, ``vz``, ``v_max``, ``a_max``, ``climb``, ``sink``.
    """
    for nm, val in (("v_max_mps", v_max_mps), ("a_max_mps2", a_max_mps2)):
        if not (isinstance(val, (int, float, np.floating, np.integer)) and np.isfinite(val) and val > 0):
            raise ValueError(f"{nm} must be a positive number, got {val!r}")
    for nm, val in (("max_climb_mps", max_climb_mps), ("max_sink_mps", max_sink_mps)):
        if val is not None and not (np.isfinite(val) and val > 0):
            raise ValueError(f"{nm} must be a positive number or None, got {val!r}")
    t, v, a = _kinematics(trajectory)
    if ax is None:
        import matplotlib.pyplot as plt

        _, axs = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
        ax_v, ax_a = axs
    elif isinstance(ax, (list, tuple, np.ndarray)):
        ax_v, ax_a = ax[0], ax[1]
    else:
        ax_v, ax_a = ax, ax.twinx()
    speed = np.linalg.norm(v, axis=1)
    acc = np.linalg.norm(a, axis=1)
    h_speed, = ax_v.plot(t, speed, color="#1f77b4", linewidth=1.5, gid="speed", label=f"speed ({label})")
    h_vz, = ax_v.plot(t, v[:, 2], color="#2ca02c", linewidth=1.0, gid="vz", label="vertical speed")
    h_vmax = ax_v.axhline(float(v_max_mps), color=_LIMIT_COLOR, linestyle="--", linewidth=1.0, gid="v_max",
                          label=f"v_max = {float(v_max_mps):g} m/s")
    hv = [h_speed, h_vz, h_vmax]
    if max_climb_mps is not None:
        hv.append(ax_v.axhline(float(max_climb_mps), color="#2ca02c", linestyle="--", linewidth=0.9, gid="climb",
                               label=f"max climb {float(max_climb_mps):g} m/s"))
    if max_sink_mps is not None:
        hv.append(ax_v.axhline(-float(max_sink_mps), color="#2ca02c", linestyle=":", linewidth=0.9, gid="sink",
                               label=f"max sink {float(max_sink_mps):g} m/s"))
    h_acc, = ax_a.plot(t, acc, color="#d62728", linewidth=1.2, gid="accel", label="|acceleration|")
    h_amax = ax_a.axhline(float(a_max_mps2), color="#d62728", linestyle="--", linewidth=1.0, gid="a_max",
                          label=f"a_max = {float(a_max_mps2):g} m/s²")
    ax_v.set_ylabel("speed (m/s)")
    ax_a.set_ylabel("acceleration (m/s²)")
    ax_a.set_xlabel("time (s)")
    if ax_a is not ax_v and ax is not None and not isinstance(ax, (list, tuple, np.ndarray)):
        ax_v.set_xlabel("time (s)")  # a twin: one x axis
    for x in (ax_v, ax_a):
        x.grid(True, alpha=0.3)
    if legend:
        if isinstance(ax, (list, tuple, np.ndarray)) or ax is None:
            legend_outside(ax_v, hv)
            legend_outside(ax_a, [h_acc, h_amax])
        else:  # twin axes: one legend for both, right of the twin's labels
            legend_outside(ax_v, hv + [h_acc, h_amax], bbox_to_anchor=(1.12, 1.0))
    return [ax_v, ax_a]
