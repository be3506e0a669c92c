"""A self-contained 3D view of a scenario in the browser (Drake's Meshcat, saved as static HTML).

::

    from trajopt.view import write_scene_html
    write_scene_html("scene.html", sc, paths={"astar": path}, trajectory=traj)

The file holds the whole viewer (three.js and Meshcat's client are inlined by
``Meshcat.StaticHtml``) and the scene, so it opens from disk with no server and
no network. What it shows:

* the terrain as a triangle mesh coloured by height (``vertical_exaggeration``
  stretches the relief; a large raster is sampled down to about
  ``max_triangles``);
* each path as a tube in its planner's colour (:func:`acoplan.plots.planner_color`,
  the colours of the matplotlib figures);
* the refined trajectory as a thicker tube coloured by speed;
* start (green) and goal (gold) markers on poles down to the terrain;
* clearance violations as red balls: the given points, or else the trajectory
  samples whose certified clearance (``acoplan.collision.scenario_model``) is
  below the scenario's clearance.

Scene units are kilometres, heights measured from the lowest terrain point and
multiplied by the exaggeration; a legend in the page's corner gives the
colours, the speed scale and the exaggeration. Meshcat's "Open Controls" panel
toggles each object (``/acoplan/paths/<name>``, ``/acoplan/trajectory``, ...).
"""

from __future__ import annotations

import html
import logging
import math
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["scene_html", "write_scene_html", "screenshot", "find_chromium", "SPEED_COLORMAP"]

#: matplotlib colormap of the trajectory's speed (its fast end, dark red, stands out on the terrain)
SPEED_COLORMAP = "turbo"
_BACKGROUND = (0.93, 0.95, 0.97)  # uniform, so the terrain stands out (and a test can tell it apart)
_KM = 1000.0
_ROOT = "/acoplan"


class _Frame:
    """World metres -> scene units (km; heights from ``z_ref_m``, times the exaggeration)."""

    def __init__(self, z_ref_m: float, exaggeration: float):
        self.z_ref_m = float(z_ref_m)
        self.k = float(exaggeration)

    def __call__(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=float).reshape(-1, 3)
        out = p / _KM
        out[:, 2] = (p[:, 2] - self.z_ref_m) * self.k / _KM
        return out


def _as_points(name: str, p) -> np.ndarray:
    if hasattr(p, "positions_m"):  # a trajectory passed as a path
        p = p.positions_m
    a = np.asarray(p, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) < 1:
        raise ValueError(f"paths[{name!r}] must be an (N, 3) array of points in metres, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"paths[{name!r}] has non-finite points")
    return a


def _rgb(color) -> np.ndarray:
    from matplotlib.colors import to_rgb

    return np.asarray(to_rgb(color), dtype=float)


def _linear(rgb) -> np.ndarray:
    """sRGB colours -> the linear values Meshcat's renderer expects (it encodes its output as
    sRGB, so passing sRGB values straight would wash every colour out)."""
    c = np.clip(np.asarray(rgb, dtype=float), 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _hex(rgb) -> str:
    r, g, b = (int(round(255 * float(np.clip(c, 0, 1)))) for c in rgb[:3])
    return f"#{r:02x}{g:02x}{b:02x}"


def _terrain_mesh(scenario, max_triangles: int):
    """Node coordinates xs, ys and heights (nx, ny) of the displayed terrain grid."""
    sx, sy = float(scenario.world.size_m[0]), float(scenario.world.size_m[1])
    quads = max(1, int(max_triangles) // 2)
    # square cells as near as the triangle budget allows ...
    step = math.sqrt(sx * sy / quads)
    # ... but no finer than an eighth of the relief's feature (finer shows nothing new)
    try:
        step = max(step, float(scenario.terrain.feature_m) / 8.0)
    except (NotImplementedError, AttributeError, TypeError, ValueError):
        pass
    nx = int(np.clip(round(sx / step) + 1, 2, 4000))
    ny = int(np.clip(round(sy / step) + 1, 2, 4000))
    xs = np.linspace(0.0, sx, nx)
    ys = np.linspace(0.0, sy, ny)
    return xs, ys, np.asarray(scenario.terrain.height_grid(xs, ys), dtype=float)


def _terrain_colors(H: np.ndarray, xs, ys, exaggeration: float) -> np.ndarray:
    """Per-node RGB: height through the upper part of matplotlib's "terrain" map (its lowest
    quarter is sea blue, wrong for land), darkened by a hillshade so the relief reads at a glance."""
    import matplotlib

    lo, hi = float(H.min()), float(H.max())
    u = (H - lo) / (hi - lo) if hi > lo else np.full_like(H, 0.5)
    cmap = matplotlib.colormaps["terrain"]
    rgb = cmap(0.25 + 0.7 * u)[..., :3]
    if len(xs) > 1 and len(ys) > 1:
        gx, gy = np.gradient(H * exaggeration, xs, ys)
        n = np.stack([-gx, -gy, np.ones_like(H)], axis=-1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        sun = np.array([-1.0, -1.0, 1.5])  # from the south-west, the side the camera looks from
        shade = np.clip(n @ (sun / np.linalg.norm(sun)), 0.0, 1.0)
        rgb = rgb * (0.55 + 0.45 * shade)[..., None]
    return rgb.reshape(-1, 3)


def _grid_faces(nx: int, ny: int) -> np.ndarray:
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    # counter-clockwise seen from above (+z), so the normals point up
    return np.concatenate([np.stack([a, b, c]), np.stack([a, c, d])], axis=1).astype(np.int32)


def _tube(points: np.ndarray, radius: float, sides: int = 8):
    """Vertices (3, K*sides), faces (3, M) and the index of the centre point of each vertex of a
    tube along ``points`` (scene units), with parallel-transported rings so it does not twist."""
    p = np.asarray(points, dtype=float)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9 * max(1.0, radius)])
    src = np.flatnonzero(keep)
    p = p[keep]
    if len(p) < 2:
        return None
    t = np.empty_like(p)
    t[1:-1] = p[2:] - p[:-2]
    t[0], t[-1] = p[1] - p[0], p[-1] - p[-2]
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    ref = np.array([0.0, 0.0, 1.0]) if abs(t[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n = np.cross(t[0], ref)
    n /= np.linalg.norm(n)
    normals = np.empty_like(p)
    for k in range(len(p)):
        n = n - np.dot(n, t[k]) * t[k]
        nn = np.linalg.norm(n)
        if nn < 1e-9:  # a reversal: start a new frame
            n = np.cross(t[k], ref if abs(np.dot(t[k], ref)) < 0.9 else np.array([0.0, 1.0, 0.0]))
            nn = np.linalg.norm(n)
        n = n / nn
        normals[k] = n
    binormals = np.cross(t, normals)
    ang = 2 * np.pi * np.arange(sides) / sides
    ring = (np.cos(ang)[None, :, None] * normals[:, None, :] + np.sin(ang)[None, :, None] * binormals[:, None, :])
    verts = (p[:, None, :] + radius * ring).reshape(-1, 3)
    K = len(p)
    k = np.arange(K - 1)[:, None]
    j = np.arange(sides)[None, :]
    j1 = (j + 1) % sides
    a, b = k * sides + j, k * sides + j1
    c, d = (k + 1) * sides + j1, (k + 1) * sides + j
    faces = np.concatenate([np.stack([a.ravel(), b.ravel(), c.ravel()]), np.stack([a.ravel(), c.ravel(), d.ravel()])],
                           axis=1)
    # a fixed light from above, baked in (the scene is lit by the ambient light only)
    shade = 0.72 + 0.28 * ring[..., 2].ravel()
    return verts.T.copy(), faces.astype(np.int32), np.repeat(src, sides), shade


def _balls(centres: np.ndarray, radius: float):
    """One mesh of low-poly balls (an octahedron subdivided once) at ``centres`` (scene units)."""
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
    f = [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)]
    verts, faces = list(v), []
    mid = {}

    def m(i, j):
        key = (min(i, j), max(i, j))
        if key not in mid:
            w = verts[i] + verts[j]
            verts.append(w / np.linalg.norm(w))
            mid[key] = len(verts) - 1
        return mid[key]

    for a, b, c in f:
        ab, bc, ca = m(a, b), m(b, c), m(c, a)
        faces += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
    V = np.asarray(verts)
    F = np.asarray(faces, dtype=np.int32)
    nv = len(V)
    allv = (centres[:, None, :] + radius * V[None, :, :]).reshape(-1, 3)
    allf = (F[None, :, :] + nv * np.arange(len(centres))[:, None, None]).reshape(-1, 3)
    return allv.T.copy(), allf.T.astype(np.int32).copy()


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.@()+-]+", "_", str(name)) or "_"


def _speed_samples(trajectory):
    """(positions (K, 3), speeds (K,)) of a trajectory duck-typed: ``positions_m`` and
    ``velocities_mps`` at its samples (the flown curve passes through them)."""
    p = np.asarray(trajectory.positions_m, dtype=float).reshape(-1, 3)
    v = getattr(trajectory, "velocities_mps", None)
    speed = (np.linalg.norm(np.asarray(v, dtype=float).reshape(-1, 3), axis=1)
             if v is not None and np.shape(v) == p.shape else np.full(len(p), np.nan))
    ok = np.isfinite(p).all(axis=1)
    return p[ok], speed[ok]


def _violations(scenario, trajectory, violations) -> np.ndarray:
    if violations is not None:
        v = np.asarray(violations, dtype=float)
        if v.size == 0:
            return np.zeros((0, 3))
        if v.ndim != 2 or v.shape[1] != 3 or not np.isfinite(v).all():
            raise ValueError(f"violations must be an (M, 3) array of finite points in metres, got shape {v.shape}")
        return v
    if trajectory is None:
        return np.zeros((0, 3))
    from acoplan.collision import scenario_model

    p, _ = _speed_samples(trajectory)
    if len(p) == 0:
        return np.zeros((0, 3))
    # certified lower bounds, exact below the clearance: "< clearance" is exactly a violation
    vals = scenario_model(scenario).values(p)
    return p[vals < float(scenario.clearance_m)]


def _check_scenario(scenario):
    for attr in ("world", "terrain", "start", "goal", "clearance_m"):
        if not hasattr(scenario, attr):
            raise TypeError(f"scenario must be an acoplan.Scenario, got {type(scenario).__name__}")


def _legend_html(title: str, note: str, lines, speed=None) -> str:
    rows = []
    for label, color, kind in lines:
        if kind == "line":
            sw = f'<span style="display:inline-block;width:22px;height:4px;background:{color};' \
                 'vertical-align:middle;margin-right:6px"></span>'
        else:
            sw = f'<span style="display:inline-block;width:10px;height:10px;border-radius:50%;background:{color};' \
                 'border:1px solid #333;vertical-align:middle;margin:0 12px 0 6px"></span>'
        rows.append(f"<div>{sw}{html.escape(label)}</div>")
    if speed is not None:
        lo, hi, stops, status = speed
        grad = ", ".join(stops)
        rows.append(f'<div style="margin-top:4px">refined trajectory{html.escape(str(status))}, speed (m/s)</div>'
                    f'<div style="display:flex;align-items:center;gap:4px"><span>{lo:.1f}</span>'
                    f'<span style="display:inline-block;width:120px;height:8px;background:linear-gradient(to right, '
                    f'{grad})"></span><span>{hi:.1f}</span></div>')
    return ('<div id="acoplan-legend" style="position:fixed;left:10px;top:10px;z-index:10;'
            'background:rgba(255,255,255,0.85);border:1px solid #999;border-radius:4px;padding:6px 9px;'
            'font:12px/1.45 sans-serif;color:#111;max-width:40vw">'
            f'<div style="font-weight:bold;margin-bottom:3px">{html.escape(title)}</div>'
            f'<div style="color:#444">{html.escape(note)}</div>' + "".join(rows) + "</div>")


def scene_html(scenario, *, paths: dict | None = None, trajectory=None, violations=None,
               vertical_exaggeration: float = 1.0, max_triangles: int = 120_000, title: str | None = None) -> str:
    """The HTML text of the scene (see the module docstring); :func:`write_scene_html` saves it.

    Parameters
    ----------
    scenario : acoplan.Scenario
    paths : {name: (N, 3) array in metres}, optional; a name's colour is its planner's
        (``spline(aco-proposed)`` and ``aco-proposed`` share one)
    trajectory : a :class:`trajopt.Trajectory` (or anything with ``positions_m`` and
        ``velocities_mps``), drawn coloured by speed; optional
    violations : (M, 3) points to mark, or None to compute them from the trajectory's
        samples (certified clearance below ``scenario.clearance_m``); an empty array marks none
    vertical_exaggeration : factor on heights (> 0), for flat country
    max_triangles : the terrain mesh's budget; a finer raster is sampled down to it
    title : the legend's heading (default: the scenario's name)
    """
    _check_scenario(scenario)
    try:
        k = float(vertical_exaggeration)
    except (TypeError, ValueError):
        k = float("nan")
    if isinstance(vertical_exaggeration, bool) or not (math.isfinite(k) and k > 0):
        raise ValueError(f"vertical_exaggeration must be a positive number, got {vertical_exaggeration!r}")
    if isinstance(max_triangles, bool) or not isinstance(max_triangles, (int, np.integer)) or max_triangles < 2:
        raise ValueError(f"max_triangles must be an integer >= 2, got {max_triangles!r}")
    if paths is not None and not isinstance(paths, dict):
        raise TypeError(f"paths must be a dict {{name: (N, 3) array}}, got {type(paths).__name__}")
    pts = {str(n): _as_points(str(n), p) for n, p in (paths or {}).items()}
    if trajectory is not None and not hasattr(trajectory, "positions_m"):
        raise TypeError(f"trajectory must be a trajopt.Trajectory (with positions_m), got {type(trajectory).__name__}")
    bad = _violations(scenario, trajectory, violations)

    from pydrake.geometry import Meshcat, MeshcatParams, Rgba, Sphere
    from pydrake.math import RigidTransform

    from acoplan.plots import GOAL_COLOR, START_COLOR, VIOLATION_COLOR, planner_color

    xs, ys, H = _terrain_mesh(scenario, int(max_triangles))
    fr = _Frame(math.floor(float(H.min())), k)

    params = MeshcatParams()
    params.host = "localhost"  # nobody connects: the server is only the scene's builder
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(max(level, logging.WARNING))  # not its "listening at http://..." line per scene
    try:
        mc = Meshcat(params)
    finally:
        drake_log.setLevel(level)
    mc.SetProperty("/Grid", "visible", False)
    mc.SetProperty("/Axes", "visible", False)
    bg = list(_BACKGROUND)
    mc.SetProperty("/Background/<object>", "top_color", bg)
    mc.SetProperty("/Background/<object>", "bottom_color", bg)
    # shading is baked into the vertex colours (a hillshade for the terrain), so only the ambient
    # light, at the intensity that shows a vertex colour as given (three.js' Lambert term is 1/pi)
    for light in ("PointLightNegativeX", "PointLightPositiveX", "FillLight", "SpotLight"):
        mc.SetProperty(f"/Lights/{light}", "visible", False)
    mc.SetProperty("/Lights/AmbientLight/<object>", "intensity", math.pi)

    X, Y = np.meshgrid(xs, ys, indexing="ij")
    tv = fr(np.stack([X.ravel(), Y.ravel(), H.ravel()], axis=1))
    mc.SetTriangleColorMesh(f"{_ROOT}/terrain", tv.T.copy(), _grid_faces(len(xs), len(ys)),
                            _linear(_terrain_colors(H, xs, ys, k)).T.copy())

    ext = fr(np.array([[float(scenario.world.size_m[0]), float(scenario.world.size_m[1]), 0.0]]))[0]
    span = float(max(ext[0], ext[1]))  # scene units
    legend = []
    used = set()
    for name, p in pts.items():
        tube = _tube(fr(p), 0.0035 * span)
        rgb = _rgb(planner_color(name))
        node = _safe_name(name)
        while node in used:  # two names that sanitise alike keep two objects
            node += "_"
        used.add(node)
        if tube is not None:
            v, f, _, shade = tube
            mc.SetTriangleColorMesh(f"{_ROOT}/paths/{node}", v, f,
                                    _linear(shade[:, None] * rgb[None, :]).T.copy())
        legend.append((name, _hex(rgb), "line"))

    speed_legend = None
    if trajectory is not None:
        import matplotlib

        tp, sp = _speed_samples(trajectory)
        tube = _tube(fr(tp), 0.0055 * span) if len(tp) >= 2 else None
        if tube is not None:
            v, f, src, shade = tube
            finite = np.isfinite(sp)
            lo = float(sp[finite].min()) if finite.any() else 0.0
            hi = float(sp[finite].max()) if finite.any() else 1.0
            u = (sp - lo) / (hi - lo) if hi > lo else np.full_like(sp, 0.5)
            cmap = matplotlib.colormaps[SPEED_COLORMAP]
            colors = cmap(np.nan_to_num(u, nan=0.0))[:, :3]
            mc.SetTriangleColorMesh(f"{_ROOT}/trajectory", v, f, _linear(shade[:, None] * colors[src]).T.copy())
            status = "" if getattr(trajectory, "feasible", True) else \
                f" ({getattr(trajectory, 'status', 'infeasible')})"
            speed_legend = (lo, hi, [_hex(cmap(x)) for x in np.linspace(0, 1, 9)], status)

    r_mark = 0.016 * span
    for name, where, color in (("start", scenario.start, START_COLOR), ("goal", scenario.goal, GOAL_COLOR)):
        c = fr(where)[0]
        rgb = _rgb(color)
        # a material colour is sRGB (three.js converts it), unlike vertex colours
        mc.SetObject(f"{_ROOT}/{name}/ball", Sphere(r_mark), Rgba(*rgb, 1.0))
        mc.SetTransform(f"{_ROOT}/{name}/ball", RigidTransform(c))
        ground = fr([[where[0], where[1], float(scenario.terrain.height(where[0], where[1]))]])[0]
        mc.SetLineSegments(f"{_ROOT}/{name}/pole", ground.reshape(3, 1), c.reshape(3, 1), 2.0,
                           Rgba(*(rgb * 0.6), 1.0))
        legend.append((f"{name} ({where[0]:.0f}, {where[1]:.0f}, {where[2]:.0f}) m", _hex(rgb), "ball"))

    if len(bad):
        shown = bad if len(bad) <= 2000 else bad[np.linspace(0, len(bad) - 1, 2000).round().astype(int)]
        v, f = _balls(fr(shown), 0.005 * span)
        rgb = _rgb(VIOLATION_COLOR)
        mc.SetTriangleColorMesh(f"{_ROOT}/violations", v, f, np.tile(_linear(rgb)[:, None], v.shape[1]))
        legend.append((f"clearance < {scenario.clearance_m:g} m: {len(bad)} point(s)", _hex(rgb), "ball"))
    elif trajectory is not None:
        legend.append((f"no clearance violation (< {scenario.clearance_m:g} m)", "#ffffff", "ball"))

    # camera: from the south-south-west, looking down about 35 degrees at the middle of the box, unless the
    # terrain hides the paths from there (a path along a valley behind a ridge): then the view that hides least
    top = float(tv[:, 2].max())
    target = np.array([ext[0] / 2, ext[1] / 2, 0.35 * top])
    fov = 45.0
    dist = 0.47 * math.hypot(ext[0], ext[1]) / math.tan(math.radians(fov / 2))
    focus = [p for p in pts.values()] + [np.asarray(scenario.start)[None], np.asarray(scenario.goal)[None]]
    if trajectory is not None:
        focus.append(np.asarray(trajectory.positions_m, dtype=float))
    direction = _camera_direction(fr(np.concatenate(focus)), tv, len(xs), len(ys), target, dist)
    cam = Meshcat.PerspectiveCamera(fov=fov, aspect=1.0, near=dist / 1000.0, far=dist * 20.0)
    mc.SetCamera(cam)
    mc.SetCameraPose(target + dist * direction, target)

    head = title if title is not None else f"{scenario.name}"
    note = (f"km; heights from {fr.z_ref_m:g} m" + (f", exaggerated x{k:g}" if k != 1 else "")
            + f"; terrain {2 * (len(xs) - 1) * (len(ys) - 1)} triangles")
    text = mc.StaticHtml()
    del mc  # stops its server
    legend_div = _legend_html(head, note, legend, speed_legend)
    return text.replace("</body>", legend_div + "\n</body>", 1)


def _camera_views():
    """Viewing directions (unit vectors from the target to the camera), the default first: from the
    south-south-west about 35 degrees down, then the other seven eighths of the compass at that
    elevation, then all eight about 60 degrees down, then from nearly overhead."""
    base = math.atan2(-0.80, -0.30)
    out = []
    for z in (0.62 / math.hypot(0.30, 0.80), 1.7):
        for k in range(8):
            a = base + k * math.pi / 4.0
            out.append(np.array([math.cos(a), math.sin(a), z]))
    out.append(np.array([-0.05, -0.15, 1.0]))
    return [d / np.linalg.norm(d) for d in out]


def _camera_direction(focus, tv, nx: int, ny: int, target, dist: float) -> np.ndarray:
    """The first of :func:`_camera_views` from which the terrain mesh ``tv`` (scene units, nx x ny
    vertices) hides at most 2 % of the ``focus`` points (paths, trajectory, start, goal), else the one
    that hides the fewest: a point is hidden when the straight line from it to the camera passes under
    the mesh (its nearest vertex) anywhere."""
    xs = tv[::ny, 0]
    ys = tv[:ny, 1]
    hs = tv[:, 2].reshape(nx, ny)
    q = focus[np.unique(np.linspace(0, len(focus) - 1, min(len(focus), 300)).round().astype(int))]
    t = np.linspace(0.02, 1.0, 64)
    dx = (xs[-1] - xs[0]) / max(nx - 1, 1)
    dy = (ys[-1] - ys[0]) / max(ny - 1, 1)
    best, best_seen = None, -1.0
    for d in _camera_views():
        cam = np.asarray(target) + dist * d
        ray = q[:, None, :] + t[None, :, None] * (cam - q)[:, None, :]
        ix = np.clip(np.rint((ray[..., 0] - xs[0]) / dx), 0, nx - 1).astype(np.int64)
        iy = np.clip(np.rint((ray[..., 1] - ys[0]) / dy), 0, ny - 1).astype(np.int64)
        over = (ray[..., 0] >= xs[0]) & (ray[..., 0] <= xs[-1]) & (ray[..., 1] >= ys[0]) & (ray[..., 1] <= ys[-1])
        seen = 1.0 - float((over & (ray[..., 2] < hs[ix, iy])).any(axis=1).mean())
        if seen >= 0.98:
            return d
        if seen > best_seen:
            best, best_seen = d, seen
    return best


def write_scene_html(path, scenario, *, paths: dict | None = None, trajectory=None, violations=None,
                     **options) -> Path:
    """Write :func:`scene_html` to ``path`` (parents created) and return it as a Path.

    ``options`` are :func:`scene_html`'s (``vertical_exaggeration``, ``max_triangles``, ``title``).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a file path, got {type(path).__name__}")
    text = scene_html(scenario, paths=paths, trajectory=trajectory, violations=violations, **options)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, out)  # a reader never sees half a file
    return out


def find_chromium() -> str | None:
    """The Chromium executable (``chromium``, ``chromium-browser``, ``google-chrome`` on PATH), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        exe = shutil.which(name)
        if exe:
            return exe
    return None


def screenshot(html_path, png_path, *, window: tuple[int, int] = (1200, 800), budget_ms: int = 8000,
               chromium: str | None = None, timeout_s: float = 180.0) -> subprocess.CompletedProcess:
    """A PNG of a saved scene, rendered by headless Chromium with software WebGL (SwiftShader).

    ``budget_ms`` is the page's virtual time before the shot (the scene loads from data
    URLs, then renders). Returns the finished process: its ``stderr`` holds the page's
    console lines (``INFO:CONSOLE``). RuntimeError when no Chromium is found or it wrote
    no PNG.
    """
    exe = chromium or find_chromium()
    if exe is None:
        raise RuntimeError("no Chromium found (Debian: apt-get install -y chromium)")
    w, h = (int(v) for v in window)
    if w < 16 or h < 16:
        raise ValueError(f"window must be at least 16 x 16 pixels, got {window!r}")
    html_path = Path(html_path).resolve()
    if not html_path.is_file():
        raise FileNotFoundError(f"html_path {str(html_path)!r} is not a file")
    png = Path(png_path).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="acoplan-chromium-") as profile:
        cmd = [exe, "--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
               "--disable-gpu-sandbox", "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--disable-extensions", "--mute-audio",
               "--hide-scrollbars", f"--user-data-dir={profile}", f"--virtual-time-budget={int(budget_ms)}",
               f"--screenshot={png}", f"--window-size={w},{h}", "--enable-logging=stderr", "--v=0",
               html_path.as_uri()]
        # no D-Bus in a container: say so, rather than have Chromium log its attempts
        env = dict(os.environ, DBUS_SESSION_BUS_ADDRESS="disabled:")
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env)
    if not png.is_file():
        raise RuntimeError(f"Chromium wrote no screenshot (exit {r.returncode}): {r.stderr[-2000:]}")
    return r
