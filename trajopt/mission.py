"""One command for a mission: plan, spline, refine, check, reduce to waypoints, export every format.

::

    python -m trajopt.mission SCENARIO.toml --out DIR [--planner astar] [--seed 0] [--tolerance-m 10]
    acoplan-mission jacksboro --out results/mission          # a bundled name works too

Writes into DIR (created if missing):

=====================  ===============================================================
trajectory.csv/.json   the refined trajectory, one row per sample, and its sidecar
path.csv/.json         the planner's raw path
mission.geojson        track and waypoints (RFC 7946)              } need a
mission.kml            track and waypoints, absolute altitudes      } geographic
mission.plan           QGroundControl plan                          } frame
mission.waypoints      QGC WPL 110 (Mission Planner, ArduPilot)     }
scene.html             the 3D view (:mod:`trajopt.view`)
altitude.png, clearance.png, speed.png   the profiles (:mod:`acoplan.plots`)
summary.txt            what the command printed
=====================  ===============================================================

The mission files (.plan, .waypoints, the waypoints of GeoJSON and KML) are written
only for a feasible trajectory whose waypoints are certified collision-free
(:func:`acoplan.waypoints.reduce_waypoints`); otherwise the summary says why.

Exit status: 0 the mission was made and exported; 1 it could not be made (the planner
found no path, the refined trajectory is infeasible, or no certified waypoints: the
files that could be written are, and the summary says what failed); 2 bad input (an
unknown scenario or planner, an unreadable file, an unusable output folder or a file in
it that cannot be written, a bad option: one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["main", "run_mission", "MissionRun"]


class BadInput(Exception):
    """A problem with the command's input: reported in one line, exit status 2."""


def _one_line(exc: BaseException) -> str:
    problems = getattr(exc, "problems", None)
    text = "; ".join(problems) if problems else str(exc)
    return " ".join(text.split())


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return v


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m trajopt.mission",
                                description="Plan, refine and export a UAV mission over a scenario's terrain.")
    p.add_argument("scenario", help="a scenario file (.toml) or a bundled scenario's name (e.g. jacksboro)")
    p.add_argument("--out", required=True, help="output folder (created if missing)")
    p.add_argument("--planner", default="astar", help="planner name (default astar; see acoplan.planners())")
    p.add_argument("--seed", type=_seed, default=0, help="planner seed (default 0; an integer >= 0)")
    p.add_argument("--tolerance-m", type=_positive, default=10.0,
                   help="largest distance of the waypoint legs from the trajectory (default 10 m)")
    p.add_argument("--no-view", action="store_true", help="skip scene.html and the profile PNGs")
    return p


class MissionRun:
    """What :func:`run_mission` made: the stages' results, the files, the summary lines."""

    def __init__(self):
        self.scenario = None
        self.plan = None
        self.spline = None
        self.trajectory = None
        self.waypoints = None
        self.files: dict[str, Path] = {}
        self.notes: list[str] = []
        self.ok = False
        self.why = ""
        self.times: dict[str, float] = {}
        self.turns_covered: tuple[bool, str] | None = None


def _load(scenario_arg: str):
    import acoplan

    try:
        return acoplan.Scenario.load(scenario_arg)
    except (acoplan.ScenarioError, OSError, ValueError) as exc:
        raise BadInput(_one_line(exc)) from None


#: every file the command may write into --out; an earlier run's are removed first, so that a folder never
#: holds a mission of another run beside this run's summary (an outside sweep found a failed run's folder
#: still holding the .plan of the run before it)
OUTPUT_FILES = ("path.csv", "path.json", "trajectory.csv", "trajectory.json", "mission.geojson", "mission.kml",
                "mission.plan", "mission.waypoints", "scene.html", "altitude.png", "clearance.png", "speed.png",
                "summary.txt")


#: written into --out by every run: the files named OUTPUT_FILES there are then this command's to replace
MARKER = ".acoplan-mission"


def _out_dir(path: Path) -> tuple[Path, list[str]]:
    """The output folder, made if needed, and the names of an earlier run's files removed from it. Files of
    those names that no run of this command wrote (no MARKER beside them) are the user's: refused, not
    removed; a folder where a file goes is refused before any work."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"--out {path}: cannot create the output folder: {exc.strerror or exc}") from None
    if not path.is_dir():
        raise BadInput(f"--out {path}: not a folder")
    for name in OUTPUT_FILES:
        if (path / name).is_dir():
            raise BadInput(f"--out {path}: cannot write {name}: a folder of that name is in the way")
    present = [name for name in OUTPUT_FILES if (path / name).is_file() or (path / name).is_symlink()]
    if present and not (path / MARKER).is_file():
        raise BadInput(f"--out {path}: holds {', '.join(present)}, not written by this command (no {MARKER} "
                       f"beside them): give a new or empty folder, or remove them")
    removed = []
    for name in present:
        try:
            (path / name).unlink()
        except OSError as exc:
            raise BadInput(f"--out {path}: cannot remove the earlier run's {name}: {exc.strerror or exc}") from None
        removed.append(name)
    try:
        (path / MARKER).write_text("written by python -m trajopt.mission; its output files here are replaced by "
                                   "its next run\n")
    except OSError as exc:
        raise BadInput(f"--out {path}: cannot write into the folder: {exc.strerror or exc}") from None
    return path, removed


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def run_mission(scenario_arg: str, out: Path, *, planner: str = "astar", seed: int = 0, tolerance_m: float = 10.0,
                view: bool = True) -> MissionRun:
    """The whole pipeline; BadInput for bad arguments, otherwise a :class:`MissionRun` (``ok`` or ``why``)."""
    import acoplan
    from acoplan import export
    from acoplan.geo import NoGeoFrame
    from acoplan.smoothing import spline_path
    from acoplan.waypoints import reduce_waypoints

    from . import Limits, refine

    run = MissionRun()
    sc = _load(scenario_arg)
    run.scenario = sc
    try:
        acoplan.planner_info(planner)
    except ValueError as exc:
        raise BadInput(_one_line(exc)) from None
    if not (isinstance(tolerance_m, (int, float)) and math.isfinite(tolerance_m) and tolerance_m > 0):
        raise BadInput(f"--tolerance-m must be a positive number, got {tolerance_m!r}")
    if not str(out).strip():  # (Path("") is the current folder)
        raise BadInput("--out: an empty path (give the folder to write into, e.g. --out results/mission)")
    out, removed = _out_dir(Path(out))
    if removed:
        run.notes.append(f"removed an earlier run's files from {out}: {', '.join(removed)}")
    limits = Limits.from_scenario(sc)

    t = time.perf_counter()
    try:
        res = acoplan.plan(sc, planner, seed=seed)
    except (TypeError, ValueError) as exc:  # a planner that needs options the command cannot give (ompl)
        raise BadInput(f"--planner {planner}: {_one_line(exc)}") from None
    run.times["plan"] = time.perf_counter() - t
    run.plan = res
    raw = np.asarray(res.path, dtype=float).reshape(-1, 3)
    if res.status != "success" or len(raw) < 2:
        run.why = f"the planner {planner} found no path ({res.status}: {res.message})"
        return run
    if float(np.linalg.norm(np.diff(raw, axis=0), axis=1).max()) <= 1e-9:
        run.why = "start and goal coincide: a mission needs a distance to fly"
        return run
    run.files["path.csv"] = export.write_csv(out / "path.csv", sc, raw, limits=limits)

    t = time.perf_counter()
    # repair: the spline may cut into a ridge the polyline avoided; pulled back to it there
    sp = spline_path(raw, scenario=sc, repair=True)
    run.spline = sp
    traj = refine(sc, sp.samples_m, limits=limits)
    run.times["refine"] = time.perf_counter() - t
    run.trajectory = traj
    if traj.curve is None:
        run.why = f"the refinement produced no trajectory ({traj.status}: {traj.message})"
        return run
    chk = acoplan.check_path(sc, traj.positions_m)
    feasible = bool(traj.feasible and chk.collision_free)
    wp = None
    if feasible:
        t = time.perf_counter()
        wp = reduce_waypoints(sc, traj, tolerance_m=tolerance_m)
        run.times["waypoints"] = time.perf_counter() - t
        run.waypoints = wp
    run.files["trajectory.csv"] = export.write_csv(out / "trajectory.csv", sc, traj, limits=limits,
                                                   waypoints=wp)
    mission = wp if (wp is not None and wp.certified) else None
    try:
        run.files["mission.geojson"] = export.write_geojson(out / "mission.geojson", sc, traj, mission)
        run.files["mission.kml"] = export.write_kml(out / "mission.kml", sc, traj, mission)
        if mission is not None:
            run.files["mission.plan"] = export.write_qgc_plan(out / "mission.plan", sc, mission)
            run.files["mission.waypoints"] = export.write_qgc_wpl(out / "mission.waypoints", sc, mission)
    except NoGeoFrame as exc:
        run.notes.append("geographic formats not written (GeoJSON, KML, .plan, .waypoints): " + _one_line(exc))
    if view:
        _views(run, sc, out, planner, raw, traj, limits, mission)
    if not feasible:
        run.why = (f"the refined trajectory is not feasible ({traj.status}: {traj.message})" if not traj.feasible
                   else f"the refined trajectory is not certified collision-free: {chk.message}")
    elif not wp.certified:
        run.why = f"no certified waypoints: {wp.message}"
    else:
        run.ok = True
        run.turns_covered = turns_covered(sc, wp)
    return run


def turns_covered(sc, wp) -> tuple[bool, str]:
    """Do the legs certify the turns' offsets too? A turn within d of the legs keeps the clearance when
    the legs are certified with the clearance + d, and stays under the ceiling when they are certified
    under the ceiling lowered by d sqrt(1 + G^2), G the terrain's slope bound (the ground under the turn
    is at most d G lower). Returns (covered, what to say)."""
    from acoplan import check_path
    from acoplan.collision import scenario_model

    d = float(wp.max_turn_offset_m)
    P = np.asarray(wp.positions_m, dtype=float)
    if d <= 0.0 or len(P) < 3:
        return True, "no turn leaves the legs"
    # the offsets hold for a turn that ends on its next leg before the next turn starts: from the acceptance
    # radius a before the waypoint, an arc of radius R through dpsi ends R sin(dpsi) - a cos(dpsi) along the
    # next leg (an outside sweep: arcs running past a 5 m leg left the legs by 300 m against a 121 m bound)
    a = np.asarray(wp.acceptance_radius_m, dtype=float)
    ang = np.asarray(wp.turn_angle_rad, dtype=float)
    R = float(wp.turn_radius_m)
    legs = np.linalg.norm(np.diff(P, axis=0), axis=1)
    for i in range(1, len(P) - 1):
        if ang[i] <= 0.0:
            continue
        end = R * math.sin(ang[i]) - a[i] * math.cos(ang[i])
        room = legs[i] - a[i + 1]
        if end > room + 1e-9:
            return False, (f"NOT covered: the turn at waypoint {i} ends {end:.1f} m along its next leg, past where "
                           f"the next turn starts ({room:.1f} m): the offsets do not bound it (a smaller "
                           f"--tolerance-m gives smaller acceptance radii; a slower vehicle, tighter turns)")
    short = []
    c = float(sc.clearance_m)
    if not check_path(sc, P, model=scenario_model(sc, clearance_m=c + d)).collision_free:
        short.append(f"the legs are not certified with {d:.2f} m more clearance (they pass "
                     f"{float(wp.check.min_clearance_m) - c:.2f} m clearer than required at their closest)")
    ceiling = getattr(sc.vehicle, "max_agl_m", None)
    if ceiling is not None:
        g = float(sc.terrain.slope_bound())
        need = d * math.sqrt(1.0 + g * g)
        low = float(ceiling) - need
        if low < 0.0 or not bool(scenario_model(sc).with_ceiling(low).segments_under_ceiling(P[:-1], P[1:]).all()):
            short.append(f"the legs are not certified under the ceiling lowered by {need:.2f} m")
    if not short:
        return True, f"certified too (the legs with {d:.2f} m more clearance" + \
            (" and under the ceiling lowered to match)" if ceiling is not None else ")")
    return False, "NOT covered: " + "; ".join(short) + " (a smaller --tolerance-m gives smaller acceptance radii)"


def _views(run, sc, out, planner, raw, traj, limits, mission) -> None:
    import matplotlib

    matplotlib.use("Agg")  # files only: no display needed
    from acoplan import plots

    from .view import write_scene_html

    paths = {planner: raw}
    if mission is not None:
        paths["waypoints"] = mission.positions_m
    run.files["scene.html"] = write_scene_html(out / "scene.html", sc, paths=paths, trajectory=traj)
    profiles = {planner: raw, "refined": traj.positions_m}
    if mission is not None:
        profiles["waypoints"] = mission.positions_m
    ax = plots.altitude_profile(sc, profiles)
    _save(ax.figure, out / "altitude.png")
    run.files["altitude.png"] = out / "altitude.png"
    ax = plots.clearance_profile(sc, profiles)
    _save(ax.figure, out / "clearance.png")
    run.files["clearance.png"] = out / "clearance.png"
    axs = plots.speed_profile(traj, limits.v_max_mps, limits.a_max_mps2, max_climb_mps=limits.max_climb_mps,
                              max_sink_mps=limits.max_sink_mps)
    first = axs[0] if isinstance(axs, (list, tuple)) else axs
    _save(first.figure, out / "speed.png")
    run.files["speed.png"] = out / "speed.png"


def summary(run: MissionRun) -> list[str]:
    """The one-screen summary of a run."""
    sc = run.scenario
    lines = [f"mission: {sc.name} ({sc.source})"]
    if run.plan is not None:
        lines.append(f"  plan      {run.plan.status}: {len(run.plan.path)} points, "
                     f"{float(run.plan.length_m):.0f} m ({run.times.get('plan', 0):.1f} s)")
    tr = run.trajectory
    if tr is not None and tr.curve is not None:
        m = tr.metrics
        agl = tr.positions_m[:, 2] - np.asarray(sc.terrain.height(tr.positions_m[:, 0], tr.positions_m[:, 1]))
        ceiling = getattr(sc.vehicle, "max_agl_m", None)
        lines.append(f"  trajectory {'feasible' if tr.feasible else 'NOT feasible'} ({tr.status}), "
                     f"{run.times.get('refine', 0):.1f} s")
        lines.append(f"    length {m.length_m:.0f} m, duration {m.duration_s:.0f} s, "
                     f"max speed {m.max_speed_mps:.1f} m/s")
        lines.append(f"    min clearance {m.min_clearance_m:.1f} m (required {sc.clearance_m:g} m), "
                     f"max height above ground {agl.max():.0f} m"
                     + (f" (ceiling {ceiling:g} m)" if ceiling is not None else " (no ceiling)"))
    wp = run.waypoints
    if wp is not None:
        lines.append(f"  waypoints {wp.count}, max deviation {wp.max_deviation_m:.2f} m (tolerance "
                     f"{wp.tolerance_m:g} m), {'certified' if wp.certified else 'NOT certified'}, "
                     f"min clearance {wp.check.min_clearance_m:.1f} m")
        lines.append(f"    turns at the waypoints may leave the legs by up to {wp.max_turn_offset_m:.2f} m (flown at "
                     f"the {wp.turn_radius_m:g} m turn radius from the acceptance radii written)")
        if run.turns_covered is not None:
            lines.append(f"    turns: {run.turns_covered[1]}")
        v = sc.vehicle
        speeds = wp.leg_speeds(v.v_max_mps, getattr(v, "max_climb_mps", None), getattr(v, "max_sink_mps", None))
        slow = speeds < v.v_max_mps
        lines.append(f"    legs flown at {v.v_max_mps:g} m/s" + (
            f"; {int(slow.sum())} slowed (down to {speeds.min():.1f} m/s) to keep the climb/sink limits"
            if slow.any() else ""))
    for n in run.notes:
        lines.append(f"  note: {n}")
    if run.files:
        out = Path(next(iter(run.files.values()))).parent
        lines.append(f"  wrote to {out}: {', '.join(run.files)}")
    ready = "mission ready" if run.turns_covered is None or run.turns_covered[0] else \
        "mission ready, but its turns are not covered by the legs' margins (see turns above)"
    lines.append("  result: " + (ready if run.ok else f"FAILED: {run.why}"))
    return lines


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        run = run_mission(args.scenario, args.out, planner=args.planner, seed=args.seed,
                          tolerance_m=args.tolerance_m, view=not args.no_view)
    except BadInput as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file in --out that cannot be written (full disk, permissions)
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"error: cannot write{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    lines = summary(run)
    text = "\n".join(lines)
    print(text)
    try:
        (Path(args.out) / "summary.txt").write_text(text + "\n")
    except OSError:
        pass
    return 0 if run.ok else 1


if __name__ == "__main__":
    sys.exit(main())
