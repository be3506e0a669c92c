"""Mission files: a refined trajectory or a planner's path as CSV, GeoJSON, KML, QGC .plan and .waypoints.

What each format holds (docs/missions.md has the details and examples):

* **CSV** (:func:`write_csv`): one row per sample, units in the column names
  (``t_s``, ``x_m``, ``vx_mps``, ``ax_mps2``, ``curvature_per_m``, ``heading_deg``, ...),
  with a JSON sidecar (``<name>.json``: the scenario and its hash, the frame, its CRS and
  origin, the limits the track was checked against, the columns and their units). A
  trajectory gives time, velocity, acceleration and speed; a path (no time law) gives
  neither, only the distance along it (``s_m``). ``lat_deg``/``lon_deg`` are there only
  when the world has a geographic frame (``geo="auto"``, the default; ``geo=True``
  demands one, ``geo=False`` leaves them out): a local world still exports its CSV.
* **GeoJSON** (:func:`to_geojson`, RFC 7946): a FeatureCollection with the track as a
  LineString of [lon, lat, alt] and the waypoints as Points.
* **KML** (:func:`to_kml`): the track and the waypoints with ``altitudeMode`` absolute.
* **QGroundControl .plan** (:func:`to_qgc_plan`): JSON, one NAV_WAYPOINT per waypoint in
  MAV_FRAME_GLOBAL (absolute altitude AMSL), DO_CHANGE_SPEED items for the legs' speeds
  (the cruise speed, less on legs that would climb or sink faster than the vehicle's
  limits: :func:`mission_items`), the planned home at the start.
* **QGC WPL 110** (:func:`to_qgc_wpl`, ``.waypoints``, as Mission Planner and ArduPilot read
  it): line 0 the home (the start), then the waypoints, frame 0 (absolute).

Altitudes are metres above mean sea level: a world's z (a DEM world's vertical datum,
NAVD88 for USGS data; a peak world's z is taken as AMSL too). RFC 7946 asks for heights
above the WGS 84 ellipsoid; no geoid model is applied here (none ships with the project,
and the autopilot formats want AMSL), so the GeoJSON's third coordinate is AMSL like
everything else, and its ``properties`` say so. KML's ``absolute`` is above sea level.

Geographic formats need a frame (:func:`acoplan.geo.frame_of`): without one they raise
:class:`acoplan.geo.NoGeoFrame` (a ValueError) saying how to give one, and write nothing.

The mission formats (.plan, .waypoints) take a :class:`acoplan.waypoints.Waypoints`
(from :func:`acoplan.waypoints.reduce_waypoints`, certified) or an (M, 3) array of
waypoints (checked here with :func:`acoplan.check_path`); a mission that is not
certified collision-free raises :class:`ExportRefused` instead of writing a file.

This module is pure numpy, json and xml: a trajectory is duck-typed (``times_s`` and
``positions_m``, called as ``traj(t, derivative)`` for velocity and acceleration), so
acoplan never imports trajopt.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .geo import NoGeoFrame, frame_of

__all__ = ["ExportRefused", "Track", "track_of", "track_columns", "scenario_digest", "sidecar", "write_csv",
           "to_geojson", "write_geojson", "to_kml", "write_kml", "to_qgc_plan", "write_qgc_plan", "to_qgc_wpl",
           "write_qgc_wpl", "mission_items", "MAV_CMD_NAV_WAYPOINT", "MAV_CMD_DO_CHANGE_SPEED", "MAV_FRAME_GLOBAL"]

#: MAVLink: MAV_CMD_NAV_WAYPOINT, MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_GLOBAL (absolute altitude AMSL),
#: MAV_FRAME_MISSION (no position)
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
#: QGroundControl's AltitudeMode "absolute" (its AltMode enum: mixed 0, relative 1, absolute 2, ...)
_QGC_ALT_ABSOLUTE = 2
#: firmwareType of the .plan: MAV_AUTOPILOT_PX4 12, MAV_AUTOPILOT_ARDUPILOTMEGA 3, generic 0
_FIRMWARE = {"px4": 12, "ardupilot": 3, "generic": 0}
#: below this speed (m/s) a sample is at rest: its heading and curvature come from the geometry
_REST_MPS = 1e-6
#: decimals written: 1e-9 deg is 0.1 mm on the ground, 1e-3 m a millimetre
_DEG_DECIMALS = 9
_M_DECIMALS = 3


class ExportRefused(ValueError):
    """A mission export that would break the clearance (or has nothing certified to write)."""


@dataclass(frozen=True, eq=False)
class Track:
    """The samples every format writes: positions, and for a trajectory its time law.

    ``times_s``, ``velocities_mps``, ``accelerations_mps2`` and ``speed_mps`` are None for a
    path. ``curvature_per_m`` is |v x a| / |v|^3 for a trajectory (the flown curve's, at
    each sample) and the Menger curvature of consecutive points for a path (and for a
    trajectory's samples at rest); 0 at the ends of a path. ``heading_deg`` is the
    direction of motion in the horizontal plane, degrees clockwise from the world's +y axis
    (grid north of a geographic frame; true north differs by the meridian convergence), in
    [0, 360); at rest (a trajectory's ends, at zero speed) and on vertical legs the
    direction towards the neighbouring sample.
    """

    positions_m: np.ndarray
    arclength_m: np.ndarray
    curvature_per_m: np.ndarray
    heading_deg: np.ndarray
    times_s: np.ndarray | None = None
    velocities_mps: np.ndarray | None = None
    accelerations_mps2: np.ndarray | None = None

    @property
    def is_trajectory(self) -> bool:
        return self.times_s is not None

    @property
    def speed_mps(self) -> np.ndarray | None:
        return None if self.velocities_mps is None else np.linalg.norm(self.velocities_mps, axis=1)


def _menger(p: np.ndarray) -> np.ndarray:
    """Curvature of the circle through each point and its two neighbours (0 at the ends)."""
    k = np.zeros(len(p))
    if len(p) < 3:
        return k
    a = np.linalg.norm(p[1:-1] - p[:-2], axis=1)
    b = np.linalg.norm(p[2:] - p[1:-1], axis=1)
    c = np.linalg.norm(p[2:] - p[:-2], axis=1)
    cross = np.linalg.norm(np.cross(p[1:-1] - p[:-2], p[2:] - p[1:-1]), axis=1)
    den = a * b * c
    with np.errstate(invalid="ignore", divide="ignore"):
        k[1:-1] = np.where(den > 1e-12, 2.0 * cross / den, 0.0)
    return k


def _chord_directions(p: np.ndarray) -> np.ndarray:
    """At each point the direction towards the next (the last: from the previous), horizontal part."""
    d = np.zeros_like(p)
    if len(p) >= 2:
        d[:-1] = p[1:] - p[:-1]
        d[-1] = p[-1] - p[-2]
    # a vertical piece has no horizontal direction: the nearest piece that has one
    h = np.hypot(d[:, 0], d[:, 1])
    good = np.flatnonzero(h > 1e-9)
    if len(good) and len(good) < len(p):
        idx = np.arange(len(p))
        nearest = good[np.clip(np.searchsorted(good, idx), 0, len(good) - 1)]
        d[h <= 1e-9] = d[nearest[h <= 1e-9]]
    return d


def _heading_deg(direction: np.ndarray) -> np.ndarray:
    # clockwise from +y (north): atan2(east, north); a hair west of north (-1e-13 deg) is north, not 360
    h = np.mod(np.degrees(np.arctan2(direction[:, 0], direction[:, 1])), 360.0)
    return np.where(h > 360.0 - 1e-9, 0.0, h)


def track_of(source) -> Track:
    """The :class:`Track` of a trajectory (``times_s``, ``positions_m``, callable) or of an (N, 3) path."""
    from .metrics import _as_path

    if isinstance(source, Track):
        return source
    if hasattr(source, "times_s") and hasattr(source, "positions_m"):
        t = np.asarray(source.times_s, dtype=float).reshape(-1)
        p = _as_path(np.asarray(source.positions_m, dtype=float), "trajectory.positions_m")
        if len(t) != len(p) or len(t) < 2 or not np.isfinite(t).all() or not (np.diff(t) > 0).all():
            status = getattr(source, "status", None)
            raise ValueError(f"the trajectory has no time law to export (times_s must be {len(p)} increasing "
                             f"finite values; status {status}: {getattr(source, 'message', '')})")
        if callable(source):
            v = np.asarray(source(t, 1), dtype=float).reshape(-1, 3)
            a = np.asarray(source(t, 2), dtype=float).reshape(-1, 3)
        else:
            v = np.asarray(source.velocities_mps, dtype=float).reshape(-1, 3)
            a = np.asarray(source.accelerations_mps2, dtype=float).reshape(-1, 3)
        speed = np.linalg.norm(v, axis=1)
        moving = speed > _REST_MPS
        geo_k = _menger(p)
        with np.errstate(invalid="ignore", divide="ignore"):
            kin = np.linalg.norm(np.cross(v, a), axis=1) / speed ** 3
        kappa = np.where(moving, kin, geo_k)
        direction = _chord_directions(p)
        hv = np.hypot(v[:, 0], v[:, 1]) > _REST_MPS
        direction[hv] = v[hv]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        return Track(p, s, kappa, _heading_deg(direction), t, v, a)
    p = _as_path(source, "path")
    if len(p) < 2:
        raise ValueError(f"path must have at least two points, got {len(p)}")
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    return Track(p, s, _menger(p), _heading_deg(_chord_directions(p)))


def _check_scenario(scenario) -> None:
    from .scenario import Scenario

    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be an acoplan.Scenario, got {type(scenario).__name__}")


def _frame(scenario, need: bool, what: str):
    """The scenario's frame; None when ``need`` is False and there is none; NoGeoFrame naming ``what``."""
    _check_scenario(scenario)
    try:
        return frame_of(scenario)
    except NoGeoFrame as exc:
        if need:
            raise NoGeoFrame(f"{what} needs a geographic frame (longitude, latitude): {exc}") from None
        return None


# -- CSV and its sidecar --------------------------------------------------------------------------------

#: column: (unit, description); the CSV's header is the column names, whose suffix is the unit
_COLUMNS = {
    "t_s": ("s", "time since the start"),
    "s_m": ("m", "distance along the track (its sample polyline)"),
    "x_m": ("m", "world x, east, from the world's south-west corner"),
    "y_m": ("m", "world y, north, from the world's south-west corner"),
    "z_m": ("m", "world z: altitude above mean sea level"),
    "vx_mps": ("m/s", "velocity, x"),
    "vy_mps": ("m/s", "velocity, y"),
    "vz_mps": ("m/s", "velocity, z"),
    "ax_mps2": ("m/s^2", "acceleration of the flown curve, x"),
    "ay_mps2": ("m/s^2", "acceleration of the flown curve, y"),
    "az_mps2": ("m/s^2", "acceleration of the flown curve, z"),
    "speed_mps": ("m/s", "|velocity|"),
    "accel_mps2": ("m/s^2", "|acceleration|"),
    "curvature_per_m": ("1/m", "curvature (|v x a| / |v|^3; a path: Menger curvature of consecutive points)"),
    "heading_deg": ("deg", "direction of motion, clockwise from the world's +y axis (grid north), [0, 360)"),
    "lat_deg": ("deg", "WGS 84 latitude"),
    "lon_deg": ("deg", "WGS 84 longitude"),
    "alt_amsl_m": ("m", "altitude above mean sea level (the world's vertical datum)"),
    "height_agl_m": ("m", "height above the terrain directly below (vertical, not the clearance)"),
}


def track_columns(scenario, source, *, geo="auto") -> dict[str, np.ndarray]:
    """The CSV's columns in order, name -> values (see :data:`_COLUMNS` for units)."""
    _check_scenario(scenario)
    if geo not in ("auto", True, False):
        raise ValueError(f"geo must be 'auto', True or False, got {geo!r}")
    tr = track_of(source)
    frame = _frame(scenario, geo is True, "the CSV's lat_deg/lon_deg columns") if geo is not False else None
    p = tr.positions_m
    cols: dict[str, np.ndarray] = {}
    if tr.is_trajectory:
        cols["t_s"] = tr.times_s
    cols["s_m"] = tr.arclength_m
    cols["x_m"], cols["y_m"], cols["z_m"] = p[:, 0], p[:, 1], p[:, 2]
    if tr.is_trajectory:
        v, a = tr.velocities_mps, tr.accelerations_mps2
        cols["vx_mps"], cols["vy_mps"], cols["vz_mps"] = v[:, 0], v[:, 1], v[:, 2]
        cols["ax_mps2"], cols["ay_mps2"], cols["az_mps2"] = a[:, 0], a[:, 1], a[:, 2]
        cols["speed_mps"] = tr.speed_mps
        cols["accel_mps2"] = np.linalg.norm(a, axis=1)
    cols["curvature_per_m"] = tr.curvature_per_m
    cols["heading_deg"] = tr.heading_deg
    if frame is not None:
        lla = frame.to_lonlat_alt(p)
        cols["lat_deg"], cols["lon_deg"] = lla[:, 1], lla[:, 0]
    cols["alt_amsl_m"] = p[:, 2]
    cols["height_agl_m"] = p[:, 2] - np.asarray(scenario.terrain.height(p[:, 0], p[:, 1]), dtype=float)
    return cols


def scenario_digest(scenario) -> str:
    """A sha256 of what defines the world and the mission: the scenario's table and its terrain's key.

    The table is :meth:`Scenario.to_dict` with a DEM's path reduced to its file name (the
    raster's content is in the terrain key), so the digest does not depend on where the
    files are."""
    d = scenario.to_dict()
    terrain = d.get("terrain")
    if isinstance(terrain, dict) and "dem" in terrain:
        terrain = dict(terrain, dem=Path(str(terrain["dem"])).name)
        d = dict(d, terrain=terrain)
    text = json.dumps(d, sort_keys=True, default=str) + repr(scenario.terrain.key)
    return hashlib.sha256(text.encode()).hexdigest()


def _plain(obj):
    """A JSON-able copy: dataclasses as dicts, numpy as lists and numbers, non-finite floats as None."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(float(obj)) else None
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def _frame_info(scenario) -> dict:
    frame = _frame(scenario, False, "")
    out = {"local": "x east, y north (m) from the world's south-west corner; z metres above mean sea level"}
    if frame is None:
        out["geographic"] = None
        return out
    lon0, lat0 = frame.origin_lonlat
    out["geographic"] = {"crs": frame.crs, "label": frame.label, "origin_x_m": frame.origin_x,
                         "origin_y_m": frame.origin_y, "origin_lon_deg": lon0, "origin_lat_deg": lat0,
                         "lonlat_crs": "EPSG:4326"}
    return out


def sidecar(scenario, source=None, *, limits=None, waypoints=None, columns=None) -> dict:
    """The JSON sidecar: scenario and hash, frame (CRS, origin), limits, verdicts, columns and units."""
    _check_scenario(scenario)
    v = scenario.vehicle
    lim = {"clearance_m": float(scenario.clearance_m),
           "max_agl_m": getattr(v, "max_agl_m", None),
           "max_climb_mps": getattr(v, "max_climb_mps", None),
           "max_sink_mps": getattr(v, "max_sink_mps", None)}
    if limits is not None:
        lim.update(_plain(limits) if not isinstance(limits, dict) else limits)
    else:
        lim.update({"v_max_mps": float(v.v_max_mps), "a_max_mps2": float(v.a_max_mps2),
                    "min_turn_radius_m": float(v.min_turn_radius_m)})
    out = {
        "format": "acoplan track",
        "scenario": {"name": scenario.name, "source": str(scenario.source), "sha256": scenario_digest(scenario),
                     "start_m": list(scenario.start_m), "goal_m": list(scenario.goal_m),
                     "world_size_m": list(scenario.world.size_m)},
        "frame": _frame_info(scenario),
        "limits": _plain(lim),
    }
    if source is not None and hasattr(source, "times_s") and not isinstance(source, np.ndarray):
        rec = {"status": str(getattr(source, "status", "")), "feasible": getattr(source, "feasible", None),
               "message": str(getattr(source, "message", ""))}
        m = getattr(source, "metrics", None)
        if m is not None:
            rec["metrics"] = _plain(m.to_dict() if hasattr(m, "to_dict") else m)
        out["trajectory"] = _plain(rec)
    if waypoints is not None:
        out["waypoints"] = _waypoint_info(waypoints, scenario, float(lim.get("v_max_mps") or v.v_max_mps))
    if columns is not None:
        out["columns"] = [{"name": c, "unit": _COLUMNS[c][0], "description": _COLUMNS[c][1]} for c in columns]
    return out


def _waypoint_info(wp, scenario, cruise_mps: float) -> dict:
    v = scenario.vehicle
    speeds = wp.leg_speeds(cruise_mps, getattr(v, "max_climb_mps", None), getattr(v, "max_sink_mps", None))
    d = np.diff(wp.positions_m, axis=0)
    vz = speeds * d[:, 2] / np.maximum(np.linalg.norm(d, axis=1), 1e-12) if len(d) else np.zeros(1)
    return _plain({"count": wp.count, "tolerance_m": wp.tolerance_m, "max_deviation_m": wp.max_deviation_m,
                   "certified": wp.certified, "status": wp.status, "message": wp.message,
                   "min_clearance_m": wp.check.min_clearance_m, "turn_radius_m": wp.turn_radius_m,
                   "max_turn_offset_m": wp.max_turn_offset_m, "cruise_speed_mps": cruise_mps,
                   "leg_speed_mps": speeds, "max_leg_climb_mps": max(0.0, float(vz.max())),
                   "max_leg_sink_mps": max(0.0, float(-vz.min())),
                   "acceptance_radius_m": wp.acceptance_radius_m, "positions_m": wp.positions_m})


def _fmt(v: float) -> str:
    return repr(float(v)) if math.isfinite(v) else ""


def write_csv(path, scenario, source, *, geo="auto", limits=None, waypoints=None, sidecar_path=None) -> Path:
    """Write the CSV (one row per sample) and its JSON sidecar (default: the same name, ``.json``).

    Values are written at full precision (Python's shortest round-trip repr)."""
    cols = track_columns(scenario, source, geo=geo)
    names = list(cols)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    data = np.column_stack([np.asarray(cols[c], dtype=float) for c in names])
    for row in data:
        w.writerow([_fmt(x) for x in row])
    path = Path(path)
    meta = sidecar(scenario, source, limits=limits, waypoints=waypoints, columns=names)
    meta["csv"] = path.name
    meta["rows"] = int(len(data))
    side = Path(sidecar_path) if sidecar_path is not None else path.with_suffix(".json")
    path.write_text(buf.getvalue())
    side.write_text(json.dumps(meta, indent=2) + "\n")
    return path


# -- waypoints for the mission formats ------------------------------------------------------------------

def _mission(scenario, waypoints, what: str):
    """A certified :class:`~acoplan.waypoints.Waypoints`, or ExportRefused saying why not."""
    from .waypoints import Waypoints, waypoints_from_points

    if waypoints is None:
        raise ExportRefused(f"{what}: no waypoints given (reduce the track with acoplan.waypoints.reduce_waypoints)")
    wp = waypoints if isinstance(waypoints, Waypoints) else waypoints_from_points(scenario, waypoints)
    if not wp.certified:
        raise ExportRefused(f"{what} refused, nothing written: the mission is not certified collision-free "
                            f"({wp.message})")
    return wp


# -- GeoJSON and KML ---------------------------------------------------------------------------------

def _lonlatalt(frame, p) -> list[list[float]]:
    lla = frame.to_lonlat_alt(p)
    return [[round(float(a), _DEG_DECIMALS), round(float(b), _DEG_DECIMALS), round(float(c), _M_DECIMALS)]
            for a, b, c in lla]


def to_geojson(scenario, source=None, waypoints=None) -> dict:
    """A GeoJSON FeatureCollection (RFC 7946): the track's LineString and the waypoints as Points.

    Either may be omitted (not both). Waypoints given here are refused unless certified."""
    frame = _frame(scenario, True, "GeoJSON")
    if source is None and waypoints is None:
        raise ValueError("to_geojson: give a track (source) or waypoints, or both")
    feats = []
    common = {"scenario": scenario.name, "altitude": "metres above mean sea level (not the WGS 84 ellipsoid)"}
    if source is not None:
        tr = track_of(source)
        props = dict(common, kind="trajectory" if tr.is_trajectory else "path", samples=int(len(tr.positions_m)),
                     length_m=float(tr.arclength_m[-1]))
        if tr.is_trajectory:
            props["duration_s"] = float(tr.times_s[-1])
        feats.append({"type": "Feature", "geometry": _line_geometry(_lonlatalt(frame, tr.positions_m)),
                      "properties": props})
    if waypoints is not None:
        wp = _mission(scenario, waypoints, "GeoJSON waypoints")
        for k, (c, r) in enumerate(zip(_lonlatalt(frame, wp.positions_m), wp.acceptance_radius_m)):
            feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": c},
                          "properties": dict(common, kind="waypoint", index=k, alt_amsl_m=c[2],
                                             acceptance_radius_m=_radius(r))})
    pts = []
    for f in feats:
        g = f["geometry"]
        if g["type"] == "Point":
            pts.append(g["coordinates"])
        elif g["type"] == "LineString":
            pts.extend(g["coordinates"])
        else:
            pts.extend(c for part in g["coordinates"] for c in part)
    allc = np.array(pts, dtype=float)
    # longitudes continued from the first point (a world across the antimeridian spans a few km, not
    # 360 degrees), then wrapped back: there the box's west edge is east of its east edge (RFC 7946 5.2)
    lon = allc[0, 0] + (allc[:, 0] - allc[0, 0] + 180.0) % 360.0 - 180.0
    west, east = (float((v + 180.0) % 360.0 - 180.0) for v in (lon.min(), lon.max()))
    if east == -180.0 and lon.max() > lon.min():
        east = 180.0  # (ending on the antimeridian from the west)
    bbox = [west, float(allc[:, 1].min()), float(allc[:, 2].min()), east, float(allc[:, 1].max()),
            float(allc[:, 2].max())]
    return {"type": "FeatureCollection", "bbox": bbox, "features": feats}


def _line_geometry(coords: list) -> dict:
    """A LineString, or, when the track crosses the antimeridian, a MultiLineString cut there
    (RFC 7946 3.1.9): each crossing gets a point on 180 and -180 degrees, latitude and altitude
    interpolated (legs are metres long, so linearly)."""
    parts = [[coords[0]]]
    for p, q in zip(coords, coords[1:]):
        d = q[0] - p[0]
        if abs(d) > 180.0:
            edge = 180.0 if d < 0 else -180.0  # (going east past 180: q's longitude came out negative)
            q_cont = q[0] + (360.0 if d < 0 else -360.0)
            t = (edge - p[0]) / (q_cont - p[0])
            lat = round(p[1] + t * (q[1] - p[1]), _DEG_DECIMALS)
            alt = round(p[2] + t * (q[2] - p[2]), _M_DECIMALS)
            parts[-1].append([edge, lat, alt])
            parts.append([[-edge, lat, alt]])
        parts[-1].append(q)
    if len(parts) == 1:
        return {"type": "LineString", "coordinates": parts[0]}
    return {"type": "MultiLineString", "coordinates": parts}


def write_geojson(path, scenario, source=None, waypoints=None) -> Path:
    doc = to_geojson(scenario, source, waypoints)  # (refusals before anything is written)
    path = Path(path)
    path.write_text(json.dumps(doc) + "\n")
    return path


_KML_NS = "http://www.opengis.net/kml/2.2"


def to_kml(scenario, source=None, waypoints=None) -> str:
    """KML 2.2: the track (LineString) and the waypoints (Placemarks), ``altitudeMode`` absolute."""
    frame = _frame(scenario, True, "KML")
    if source is None and waypoints is None:
        raise ValueError("to_kml: give a track (source) or waypoints, or both")
    ET.register_namespace("", _KML_NS)
    q = f"{{{_KML_NS}}}"
    root = ET.Element(q + "kml")
    doc = ET.SubElement(root, q + "Document")
    ET.SubElement(doc, q + "name").text = f"{scenario.name} mission"
    ET.SubElement(doc, q + "description").text = ("altitudes in metres above mean sea level (altitudeMode absolute); "
                                                  f"scenario sha256 {scenario_digest(scenario)}")

    def coords(p):
        return " ".join(f"{a:.{_DEG_DECIMALS}f},{b:.{_DEG_DECIMALS}f},{c:.{_M_DECIMALS}f}"
                        for a, b, c in frame.to_lonlat_alt(p))

    if source is not None:
        tr = track_of(source)
        pm = ET.SubElement(doc, q + "Placemark")
        ET.SubElement(pm, q + "name").text = "trajectory" if tr.is_trajectory else "path"
        ls = ET.SubElement(pm, q + "LineString")
        ET.SubElement(ls, q + "altitudeMode").text = "absolute"
        ET.SubElement(ls, q + "coordinates").text = coords(tr.positions_m)
    if waypoints is not None:
        wp = _mission(scenario, waypoints, "KML waypoints")
        folder = ET.SubElement(doc, q + "Folder")
        ET.SubElement(folder, q + "name").text = "waypoints"
        for k, p in enumerate(wp.positions_m):
            pm = ET.SubElement(folder, q + "Placemark")
            ET.SubElement(pm, q + "name").text = f"WP{k}"
            pt = ET.SubElement(pm, q + "Point")
            ET.SubElement(pt, q + "altitudeMode").text = "absolute"
            ET.SubElement(pt, q + "coordinates").text = coords(p[None, :])
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_kml(path, scenario, source=None, waypoints=None) -> Path:
    text = to_kml(scenario, source, waypoints)
    path = Path(path)
    path.write_text(text)
    return path


# -- autopilot missions ---------------------------------------------------------------------------------

def _home(scenario, frame, wp) -> list[float]:
    """The planned home: the first waypoint's place, on the ground (the terrain's altitude there)."""
    p = wp.positions_m[0]
    ground = float(np.asarray(scenario.terrain.height(np.array([p[0]]), np.array([p[1]])), dtype=float).ravel()[0])
    lon, lat, _ = frame.to_lonlat_alt([p[0], p[1], ground])
    return [float(lat), float(lon), ground]


def mission_items(scenario, waypoints, *, cruise_speed_mps: float | None = None) -> list[dict]:
    """The mission's MAVLink items, as exported (before any home item): dicts of seq, frame, command,
    params 1..4, lat_deg, lon_deg, alt_m (AMSL), autocontinue.

    Item 0 sets the speed of the first leg; a NAV_WAYPOINT follows per waypoint, and after a
    waypoint whose outgoing leg needs another speed, a DO_CHANGE_SPEED (an autopilot runs it on
    reaching that waypoint). A leg is flown at the cruise speed (default ``vehicle.v_max_mps``)
    unless it would then climb faster than ``vehicle.max_climb_mps`` or sink faster than
    ``max_sink_mps`` (:meth:`acoplan.waypoints.Waypoints.leg_speeds`)."""
    frame = _frame(scenario, True, "a MAVLink mission")
    wp = _mission(scenario, waypoints, "the mission")
    v = scenario.vehicle
    speed = float(cruise_speed_mps if cruise_speed_mps is not None else v.v_max_mps)
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"cruise_speed_mps must be a positive number, got {cruise_speed_mps!r}")
    legs = wp.leg_speeds(speed, getattr(v, "max_climb_mps", None), getattr(v, "max_sink_mps", None))

    def change(s):
        # DO_CHANGE_SPEED: param1 speed type 1 (ground speed), param2 the speed, param3 -1 (throttle unchanged)
        return dict(frame=MAV_FRAME_MISSION, command=MAV_CMD_DO_CHANGE_SPEED,
                    params=[1.0, round(float(s), 3), -1.0, 0.0], lat_deg=0.0, lon_deg=0.0, alt_m=0.0, autocontinue=1)

    items = [change(legs[0] if len(legs) else speed)]
    current = items[0]["params"][1]
    lla = frame.to_lonlat_alt(wp.positions_m)
    for k, ((lon, lat, alt), r) in enumerate(zip(lla, wp.acceptance_radius_m)):
        # NAV_WAYPOINT: param1 hold 0 s, param2 acceptance radius, param3 pass radius 0 (through the
        # waypoint), param4 yaw NaN (the autopilot's own heading)
        items.append(dict(frame=MAV_FRAME_GLOBAL, command=MAV_CMD_NAV_WAYPOINT,
                          params=[0.0, _radius(r), 0.0, float("nan")],
                          lat_deg=round(float(lat), _DEG_DECIMALS), lon_deg=round(float(lon), _DEG_DECIMALS),
                          alt_m=round(float(alt), _M_DECIMALS), autocontinue=1))
        if 0 < k < len(legs) and round(float(legs[k]), 3) != current:
            items.append(change(legs[k]))
            current = items[-1]["params"][1]
    for seq, it in enumerate(items):
        it["seq"] = seq
    return items


def _radius(r) -> float:
    """An acceptance radius as written: mm, and at least 1 mm (MAVLink reads 0 as "the autopilot's default
    radius", metres; an outside sweep found radii under 0.5 mm written as 0)."""
    return max(round(float(r), 3), 0.001)


def to_qgc_plan(scenario, waypoints, *, cruise_speed_mps: float | None = None, firmware: str = "px4",
                vehicle_type: int = 1) -> dict:
    """A QGroundControl ``.plan`` (JSON): the speed item, absolute-altitude waypoints, home at the start.

    ``firmware`` "px4", "ardupilot" or "generic" (the plan's firmwareType); ``vehicle_type`` the
    MAV_TYPE (1 fixed wing, the default: a turn-radius-limited vehicle; 2 quadrotor)."""
    if firmware not in _FIRMWARE:
        raise ValueError(f"firmware must be one of {', '.join(_FIRMWARE)}, got {firmware!r}")
    if isinstance(vehicle_type, bool) or not isinstance(vehicle_type, int) or not 0 <= vehicle_type <= 255:
        raise ValueError(f"vehicle_type must be a MAV_TYPE (an integer in [0, 255]), got {vehicle_type!r}")
    frame = _frame(scenario, True, "a QGroundControl .plan")
    wp = _mission(scenario, waypoints, "QGroundControl .plan")
    items = mission_items(scenario, wp, cruise_speed_mps=cruise_speed_mps)
    out = []
    for it in items:
        p = [*it["params"], it["lat_deg"], it["lon_deg"], it["alt_m"]]
        p = [None if isinstance(v, float) and not math.isfinite(v) else v for v in p]
        d = {"autoContinue": True, "command": it["command"], "doJumpId": it["seq"] + 1, "frame": it["frame"],
             "params": p, "type": "SimpleItem"}
        if it["command"] == MAV_CMD_NAV_WAYPOINT:
            d.update({"AMSLAltAboveTerrain": None, "Altitude": it["alt_m"], "AltitudeMode": _QGC_ALT_ABSOLUTE})
        out.append(d)
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {"cruiseSpeed": float(cruise_speed_mps if cruise_speed_mps is not None
                                         else scenario.vehicle.v_max_mps), "firmwareType": _FIRMWARE[firmware],
                    "globalPlanAltitudeMode": _QGC_ALT_ABSOLUTE, "hoverSpeed": 5, "items": out,
                    "plannedHomePosition": _home(scenario, frame, wp), "vehicleType": vehicle_type, "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_qgc_plan(path, scenario, waypoints, **kw) -> Path:
    doc = to_qgc_plan(scenario, waypoints, **kw)
    path = Path(path)
    path.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    return path


def to_qgc_wpl(scenario, waypoints, *, cruise_speed_mps: float | None = None) -> str:
    """The QGC WPL 110 text (``.waypoints``): line 0 the home, then the speed item and the waypoints.

    Tab-separated: index, current, frame, command, param1..4, lat, lon, alt, autocontinue.
    ArduPilot's convention: item 0 is the home (absolute altitude, frame 0)."""
    frame = _frame(scenario, True, "a .waypoints mission")
    wp = _mission(scenario, waypoints, ".waypoints")
    items = mission_items(scenario, wp, cruise_speed_mps=cruise_speed_mps)
    lat, lon, alt = _home(scenario, frame, wp)
    rows = [[0, 1, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, lat, lon, alt, 1]]
    for it in items:
        rows.append([it["seq"] + 1, 0, it["frame"], it["command"], *it["params"], it["lat_deg"], it["lon_deg"],
                     it["alt_m"], it["autocontinue"]])

    def cell(k, v):
        if k in (8, 9):
            return f"{float(v):.{_DEG_DECIMALS}f}"
        if k == 10:
            return f"{float(v):.{_M_DECIMALS}f}"
        if isinstance(v, float):
            # a NaN yaw is written as 0: Mission Planner's files hold numbers only
            return "0" if not math.isfinite(v) else repr(v)
        return str(v)

    return "QGC WPL 110\n" + "".join("\t".join(cell(k, v) for k, v in enumerate(r)) + "\n" for r in rows)


def write_qgc_wpl(path, scenario, waypoints, **kw) -> Path:
    text = to_qgc_wpl(scenario, waypoints, **kw)
    path = Path(path)
    path.write_text(text)
    return path
