"""World families: a generator of scenarios described by a TOML file.

A family file says how to draw a world; ``family + index`` gives one world,
the same on every machine::

    [family]
    name = "corners-relief"
    description = "..."

    [world]
    size_m = [10000.0, 10000.0, 2000.0]
    cell_m = 100.0                   # or [dx, dy, dz]

    [terrain]
    kind = "peaks"                   # the peak model of acoplan's scenario files
    base_m = [0.0, 200.0]            # a number, or [low, high]: drawn per world
    count = [4, 40]                  # hills: an integer or [low, high] (inclusive)
    height_m = [150.0, 1500.0]       # per hill
    width_m = [300.0, 1500.0]        # sx_m and sy_m, each drawn
    pits = [0, 4]                    # optional: depressions (negative h_m); default 0
    pit_depth_m = [50.0, 200.0]
    pit_width_m = [400.0, 1200.0]
    keep_clear_m = 1200.0            # no hill or pit centre this close (horizontally) to start or goal

    [mission]
    placement = "opposite-corners"   # or "min-distance"
    corners = "any"                  # opposite-corners: "any" (one of the 4 diagonal directions drawn
                                     # per world) or one of "sw-ne", "ne-sw", "se-nw", "nw-se"
    corner_margin_m = 300.0          # opposite-corners: start and goal this far from both edges
    min_distance_m = 7000.0          # min-distance: horizontal start-goal distance at least this
    edge_margin_m = 300.0            # min-distance: start and goal this far from the edges
    altitude_m = [100.0, 300.0]      # start and goal this high above the terrain below them
    clearance_m = 50.0
    attempts = 20                    # draws of a world before it is skipped (default 20)

    [vehicle]                        # optional, as in a scenario file
    v_max_mps = 20.0
    a_max_mps2 = 4.0
    min_turn_radius_m = 200.0

A family over real terrain cuts windows of one DEM at random places (``kind =
"raster-window"``; the world's x/y extent is the window's, so ``[world]`` has
``cell_m`` and ``top_m`` as a DEM scenario's, and hills and pits are not drawn)::

    [world]
    cell_m = [100.0, 100.0, 25.0]
    top_m = 1400.0                   # the top of the flight volume, m above mean sea level
    [terrain]
    kind = "raster-window"
    dem = "../dem/jacksboro_fault_dem.tif"   # relative to the family file
    window_m = [5000.0, 5000.0]      # the window's size; its centre is drawn inside the raster
    resample_m = 80.0                # optional, as in a scenario file (also crs)

In a geographic raster (degrees) the window is ``bounds_lonlat`` of that size at
its centre's latitude (the loader then reprojects it, so the extent is close
to, not exactly, ``window_m``); in a projected one it is ``bounds`` in the
raster's own units, taken as metres. The generated scenario files name the DEM
by its absolute path.

Determinism: world ``i`` is drawn by ``numpy.random.default_rng(SeedSequence([*hash words, i]))``
where the hash is :attr:`Family.content_hash`, the SHA-256 of the parsed file
in canonical JSON (comments and layout do not matter; every value does) and
:data:`GENERATOR_VERSION`. Every number written is rounded to 0.1 m (start and
goal altitudes up, which only increases their clearance), so the world file is
the same text on every machine.

Placement: a draw places start and goal (corners, or random points at the
minimum distance), then the hills and pits outside the keep-clear discs, then
the start and goal altitudes above the terrain. A draw fails when a hill
cannot be placed outside the discs, or start or goal would be above the world's
top or closer to the terrain than the clearance (a steep slope); then the world
is drawn again, up to ``attempts`` times, and after that skipped: a skipped
world is counted and reported with its reason, never dropped silently. Every
generated world is validated by :meth:`acoplan.Scenario.from_dict` (start and
goal inside the world and clear of the terrain by the clearance) before it is
written.

Generated worlds are written as ordinary scenario files
(``<out>/worlds/<family>-<hash8>/<family>-<index>.toml``, with a copy of the
family file as ``family.toml``), so any run can be reproduced alone:
``python -m benchmarks.run <that file>``.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = ["Family", "FamilyError", "GeneratedWorld", "Skipped", "load_family", "family_path", "family_names",
           "families_dir", "parse_worlds", "generate", "write_worlds", "scenario_toml", "GENERATOR_VERSION"]

#: bump when the generator draws differently: every world (and so every run key) changes with it
GENERATOR_VERSION = 1
MAX_FAMILY_BYTES = 1 << 20
MAX_WORLDS = 100_000
MAX_ATTEMPTS = 1000
#: a hill or pit centre is drawn at most this often to fall outside the keep-clear discs
_CENTRE_TRIES = 200
_CORNERS = ("sw-ne", "ne-sw", "se-nw", "nw-se")
_KINDS = ("peaks", "raster-window")

_TOP = {"family", "world", "terrain", "mission", "vehicle"}
_SECTIONS = {  # section: (required, optional)
    "family": (("name",), ("description",)),
    "world": (("cell_m",), ("size_m", "top_m")),
    "terrain": (("kind",), ("base_m", "count", "height_m", "width_m", "pits", "pit_depth_m", "pit_width_m",
                            "keep_clear_m", "dem", "window_m", "resample_m", "crs")),
    "mission": (("placement", "altitude_m", "clearance_m"),
                ("corners", "corner_margin_m", "min_distance_m", "edge_margin_m", "attempts")),
    "vehicle": (("v_max_mps", "a_max_mps2", "min_turn_radius_m"), ("max_agl_m", "max_climb_mps", "max_sink_mps")),
}


class FamilyError(ValueError):
    """A family file that cannot be used; ``problems`` lists every problem, each naming file and key."""

    def __init__(self, *problems: str):
        self.problems = list(problems)
        super().__init__("\n".join(problems))


# ------------------------------------------------------------------------------------------ files

def families_dir() -> Path:
    from acoplan.paths import data_dir

    return data_dir() / "families"


def family_names() -> list[str]:
    """Names of the bundled families (``data/families/NAME.toml``)."""
    try:
        d = families_dir()
    except (OSError, FileNotFoundError):
        return []
    return sorted(p.stem for p in d.glob("*.toml") if p.is_file()) if d.is_dir() else []


def _bare(text: str) -> bool:
    return "/" not in text and "\\" not in text and not text.endswith(".toml")


def family_path(arg: str) -> Path | None:
    """The family file an argument names, or None if it names a scenario.

    A path is a family file when its top-level table has ``[family]`` (a scenario file may not); a
    bare name is a bundled family when it is no bundled scenario's name.
    """
    if _bare(arg):
        from acoplan.paths import scenario_names

        try:
            if arg in scenario_names():
                return None
        except (OSError, ValueError):
            pass
        return families_dir() / f"{arg}.toml" if arg in family_names() else None
    p = Path(arg)
    try:
        if not p.is_file() or p.stat().st_size > MAX_FAMILY_BYTES:
            return None
        head = p.read_bytes()
    except OSError:
        return None
    # a cheap look before parsing: a family has a [family] table (tomllib checks the rest)
    if not re.search(rb"^\s*\[\s*family\s*\]", head, re.M):
        return None
    return p


def parse_worlds(text: str) -> range:
    """``"A:B"`` (indices A..B-1, as a Python slice) or ``"I"`` (world I alone). ValueError."""
    t = str(text).strip()
    m = re.fullmatch(r"(\d{1,9})\s*:\s*(\d{1,9})", t)
    if m:
        a, b = int(m[1]), int(m[2])
        if b <= a:
            raise ValueError(f"--worlds {text!r}: the range A:B needs A < B (indices A..B-1)")
    elif re.fullmatch(r"\d{1,9}", t):
        a, b = int(t), int(t) + 1
    else:
        raise ValueError(f"--worlds {text!r}: expected A:B (worlds A..B-1, e.g. 0:100) or one index I")
    if b - a > MAX_WORLDS:
        raise ValueError(f"--worlds {text!r}: more than {MAX_WORLDS} worlds in one sweep")
    return range(a, b)


# ------------------------------------------------------------------------------------------ the family

@dataclass(frozen=True)
class Span:
    """A value drawn uniformly in [lo, hi] (lo == hi: fixed)."""

    lo: float
    hi: float

    def draw(self, rng) -> float:
        return self.lo if self.lo == self.hi else float(rng.uniform(self.lo, self.hi))

    def draw_int(self, rng) -> int:
        return int(self.lo) if self.lo == self.hi else int(rng.integers(int(self.lo), int(self.hi) + 1))

    def describe(self, unit="m") -> str:
        u = f" {unit}" if unit else ""
        return f"{self.lo:g}{u}" if self.lo == self.hi else f"{self.lo:g}-{self.hi:g}{u}"


@dataclass(frozen=True)
class Family:
    name: str
    description: str
    path: str
    content_hash: str            # sha256 hex of the canonical content and the generator version
    data: dict = field(repr=False, compare=False)
    size_m: tuple
    cell_m: Any
    kind: str
    base_m: Span
    count: Span
    height_m: Span
    width_m: Span
    pits: Span
    pit_depth_m: Span
    pit_width_m: Span
    keep_clear_m: float
    placement: str
    corners: str
    corner_margin_m: float
    min_distance_m: float
    edge_margin_m: float
    altitude_m: Span
    clearance_m: float
    attempts: int
    vehicle: dict | None
    # raster windows (kind "raster-window"): the DEM (absolute path), the window and its options
    dem: str | None = None
    window_m: tuple | None = None
    resample_m: float | None = None
    crs: str | None = None
    raster_bounds: tuple | None = None   # (west, south, east, north) in the raster's CRS
    raster_geographic: bool = False

    @property
    def short_hash(self) -> str:
        return self.content_hash[:8]

    @property
    def slug(self) -> str:
        return re.sub(r"[^A-Za-z0-9_.-]+", "_", self.name)

    def world_name(self, index: int) -> str:
        return f"{self.name}-{index}"

    def describe(self) -> str:
        t = (f"{self.count.describe('')} hills {self.height_m.describe()} high, {self.width_m.describe()} wide")
        if self.pits.hi > 0:
            t += f"; {self.pits.describe('')} pits {self.pit_depth_m.describe()} deep"
        if self.kind == "raster-window":
            where = (f"start and goal at opposite corners ({self.corners}, {self.corner_margin_m:g} m in)"
                     if self.placement == "opposite-corners" else
                     f"start and goal at least {self.min_distance_m:g} m apart")
            return (f"{self.window_m[0]:g} x {self.window_m[1]:g} m windows of {Path(self.dem).name} at random "
                    f"places, up to {self.size_m[2]:g} m; {where}, {self.altitude_m.describe()} above the terrain; "
                    f"clearance {self.clearance_m:g} m")
        where = (f"start and goal at opposite corners ({self.corners}, {self.corner_margin_m:g} m in)"
                 if self.placement == "opposite-corners" else
                 f"start and goal at least {self.min_distance_m:g} m apart")
        return (f"{' x '.join(f'{s:g}' for s in self.size_m)} m world; {t}; {where}, "
                f"{self.altitude_m.describe()} above the terrain; clearance {self.clearance_m:g} m")


def _num(x) -> str:
    """A number for a message: whole numbers in full (10000, not 1e+04), others as %g."""
    x = float(x)
    return f"{int(x):d}" if x.is_integer() and abs(x) < 1e15 else f"{x:g}"


class _Check:
    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []

    def add(self, key: str, msg: str) -> None:
        self.problems.append(f"{self.source}: {key}: {msg}")

    def keys(self, table: Mapping, sec: str) -> None:
        required, optional = _SECTIONS[sec]
        allowed = set(required) | set(optional)
        for k in table:
            if k not in allowed:
                self.add(f"{sec}.{k}", f"unknown key (allowed here: {', '.join(sorted(allowed))})")
        for k in required:
            if k not in table:
                self.add(f"{sec}.{k}", "missing key")

    def number(self, v, key, lo=None, hi=None, positive=False, integer=False):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.add(key, f"expected a number, got {v!r}"[:200])
            return None
        if integer and not (isinstance(v, int) or float(v).is_integer()):
            self.add(key, f"expected an integer, got {v!r}")
            return None
        try:
            x = float(v)
        except OverflowError:
            self.add(key, "too large")
            return None
        if not math.isfinite(x):
            self.add(key, f"must be finite, got {x}")
            return None
        if positive and x <= 0:
            self.add(key, f"must be positive, got {_num(x)}")
            return None
        if lo is not None and x < lo:
            self.add(key, f"must be at least {_num(lo)}, got {_num(x)}")
            return None
        if hi is not None and x > hi:
            self.add(key, f"must be at most {_num(hi)}, got {_num(x)}")
            return None
        return x

    def span(self, v, key, default=None, integer=False, **kw) -> Span | None:
        if v is None:
            return default
        if isinstance(v, (list, tuple)):
            if len(v) != 2:
                self.add(key, f"expected a number or [low, high], got {v!r}"[:200])
                return None
            lo = self.number(v[0], f"{key}[0]", integer=integer, **kw)
            hi = self.number(v[1], f"{key}[1]", integer=integer, **kw)
            if lo is None or hi is None:
                return None
            if lo > hi:
                self.add(key, f"low {lo:g} is above high {hi:g}")
                return None
            return Span(lo, hi)
        x = self.number(v, key, integer=integer, **kw)
        return None if x is None else Span(x, x)


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def load_family(path: str | Path) -> Family:
    """Read and check a family file. Raises :class:`FamilyError` listing every problem."""
    p = Path(path)
    src = str(p)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise FamilyError(f"{src}: cannot read the family file: {exc.strerror or exc}") from None
    if len(raw) > MAX_FAMILY_BYTES:
        raise FamilyError(f"{src}: larger than {MAX_FAMILY_BYTES} bytes")
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise FamilyError(f"{src}: not UTF-8 text") from None
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise FamilyError(f"{src}: not valid TOML: {exc}") from None
    r = _Check(src)
    for k in data:
        if k not in _TOP:
            r.add(k, f"unknown key (allowed at the top: {', '.join(sorted(_TOP))})")
    tabs = {}
    for sec in _SECTIONS:
        t = data.get(sec)
        if t is None:
            if sec != "vehicle":
                r.add(sec, "missing section")
            tabs[sec] = {}
            continue
        if not isinstance(t, dict):
            r.add(sec, "expected a table")
            tabs[sec] = {}
            continue
        r.keys(t, sec)
        tabs[sec] = t

    fam = tabs["family"]
    name = fam.get("name", "")
    if not isinstance(name, str) or not name.strip():
        r.add("family.name", "expected a non-empty string")
        name = "family"
    elif len(name) > 100 or any(unicodedata.category(c)[0] in "CZ" and c != " " for c in name):
        r.add("family.name", "at most 100 characters, no control or separator characters but spaces")
    desc = fam.get("description", "")
    if not isinstance(desc, str) or len(desc) > 5000:
        r.add("family.description", "expected a string of at most 5000 characters")
        desc = ""

    w = tabs["world"]
    size = w.get("size_m")
    t = tabs["terrain"]
    raster = t.get("kind") == "raster-window"
    if raster:
        if "size_m" in w:
            r.add("world.size_m", "a raster-window family's x/y extent is its window's: give world.top_m and "
                                  "terrain.window_m instead")
        top_m = r.number(w.get("top_m"), "world.top_m", positive=True, hi=1e5) if "top_m" in w else None
        if "top_m" not in w:
            r.add("world.top_m", "missing key (the top of the flight volume, m above mean sea level)")
        win = t.get("window_m")
        window = None
        if not (isinstance(win, list) and len(win) == 2):
            r.add("terrain.window_m", f"expected [x, y] in metres, got {win!r}"[:200])
        else:
            window = tuple(r.number(v, f"terrain.window_m[{i}]", positive=True, hi=1e6) for i, v in enumerate(win))
            window = None if None in window else window
        size = (window[0], window[1], top_m) if window and top_m else None
        for k in ("base_m", "count", "height_m", "width_m", "pits", "pit_depth_m", "pit_width_m", "keep_clear_m"):
            if k in t:
                r.add(f"terrain.{k}", "only for kind = \"peaks\" (a raster window's relief is the DEM's)")
    elif not (isinstance(size, list) and len(size) == 3):
        if "size_m" in w:
            r.add("world.size_m", f"expected a list of 3 numbers, got {size!r}"[:200])
        elif tabs["world"] or "world" in data:
            r.add("world.size_m", "missing key")
        size = None
    else:
        size = [r.number(v, f"world.size_m[{i}]", positive=True, hi=1e6) for i, v in enumerate(size)]
        size = None if None in size else tuple(size)
    cell = w.get("cell_m")
    if isinstance(cell, list):
        cells = [r.number(v, f"world.cell_m[{i}]", positive=True) for i, v in enumerate(cell)]
        if len(cell) != 3:
            r.add("world.cell_m", "expected a number or a list of 3 numbers")
            cells = [None]
        cell_t = None if None in cells else tuple(cells)
    elif cell is not None:
        c = r.number(cell, "world.cell_m", positive=True)
        cell_t = None if c is None else (c, c, c)
    else:
        cell_t = None
    if not raster:
        for k in ("top_m",):
            if k in w:
                r.add(f"world.{k}", "only for kind = \"raster-window\" (a peak family's box is world.size_m)")
        for k in ("dem", "window_m", "resample_m", "crs"):
            if k in t:
                r.add(f"terrain.{k}", "only for kind = \"raster-window\"")
    if size and cell_t:
        nodes = 1
        for s, c in zip(size, cell_t):
            nodes *= int(s // c) + 1
        from acoplan.world import DEFAULT_MAX_NODES

        if nodes > DEFAULT_MAX_NODES:
            r.add("world.cell_m", f"{nodes} grid nodes, more than acoplan builds ({DEFAULT_MAX_NODES}); "
                                  "use larger cells")

    kind = t.get("kind")
    if kind is not None and kind not in _KINDS:
        r.add("terrain.kind", f"expected one of {', '.join(_KINDS)}, got {kind!r}"[:300])
    dem = resample = crs = rbounds = None
    geographic = False
    if raster:
        dem, resample, crs, rbounds, geographic = _check_raster(r, t, p, size)
    top = size[2] if size else 1e6
    base = r.span(t.get("base_m"), "terrain.base_m", Span(0.0, 0.0), lo=-1e5, hi=1e5)
    count = r.span(t.get("count"), "terrain.count", Span(0, 0), integer=True, lo=0, hi=10_000)
    # (numbers are written to 0.1 m: a smaller height is a peak of 0 m, refused in every world; an outside sweep)
    height = r.span(t.get("height_m"), "terrain.height_m", None, lo=0.1, hi=1e5)
    width = r.span(t.get("width_m"), "terrain.width_m", None, lo=1.0, hi=1e7)
    pits = r.span(t.get("pits"), "terrain.pits", Span(0, 0), integer=True, lo=0, hi=10_000)
    pit_depth = r.span(t.get("pit_depth_m"), "terrain.pit_depth_m", None, lo=0.1, hi=1e5)
    pit_width = r.span(t.get("pit_width_m"), "terrain.pit_width_m", None, lo=1.0, hi=1e7)
    if count and count.hi > 0:
        for v, k in ((height, "height_m"), (width, "width_m")):
            if v is None and f"{k}" not in t:
                r.add(f"terrain.{k}", "missing key (needed when count > 0)")
    if pits and pits.hi > 0:
        for v, k in ((pit_depth, "pit_depth_m"), (pit_width, "pit_width_m")):
            if v is None and k not in t:
                r.add(f"terrain.{k}", "missing key (needed when pits > 0)")
    if count and pits and count.hi + pits.hi > 10_000:
        r.add("terrain.count", "more than 10000 hills and pits")
    keep = r.number(t.get("keep_clear_m", 0.0), "terrain.keep_clear_m", lo=0.0, hi=1e7)

    m = tabs["mission"]
    placement = m.get("placement")
    if placement is not None and placement not in ("opposite-corners", "min-distance"):
        r.add("mission.placement", f"expected \"opposite-corners\" or \"min-distance\", got {placement!r}"[:200])
    corners = m.get("corners", "any")
    if corners not in ("any",) + _CORNERS:
        r.add("mission.corners", f"expected \"any\" or one of {', '.join(_CORNERS)}, got {corners!r}"[:200])
    cmargin = r.number(m.get("corner_margin_m", 300.0), "mission.corner_margin_m", lo=0.0)
    min_dist = r.number(m.get("min_distance_m", 0.0), "mission.min_distance_m", lo=0.0)
    emargin = r.number(m.get("edge_margin_m", 0.0), "mission.edge_margin_m", lo=0.0)
    clearance = r.number(m.get("clearance_m"), "mission.clearance_m", lo=0.0, hi=1e4) \
        if "clearance_m" in m else None
    altitude = r.span(m.get("altitude_m"), "mission.altitude_m", None, lo=0.0, hi=1e6)
    attempts = r.number(m.get("attempts", 20), "mission.attempts", integer=True, lo=1, hi=MAX_ATTEMPTS)
    if altitude is not None and clearance is not None and altitude.lo < clearance:
        r.add("mission.altitude_m", f"low {altitude.lo:g} m is below mission.clearance_m = {clearance:g} m: "
                                    "start or goal would be too close to the terrain")
    if size and altitude is not None and altitude.lo >= top:
        r.add("mission.altitude_m", f"low {altitude.lo:g} m is not below the world's top ({top:g} m)")
    if size and placement == "opposite-corners" and cmargin is not None \
            and not (2 * cmargin < size[0] and 2 * cmargin < size[1]):
        r.add("mission.corner_margin_m", f"{cmargin:g} m: start and goal would not be on opposite sides")
    if size and placement == "min-distance" and min_dist is not None and emargin is not None:
        if 2 * emargin >= min(size[0], size[1]):
            r.add("mission.edge_margin_m", f"{emargin:g} m leaves no room inside the world")
        elif min_dist > math.hypot(size[0] - 2 * emargin, size[1] - 2 * emargin):
            r.add("mission.min_distance_m", f"{min_dist:g} m is longer than the world's diagonal within the "
                                            "edge margin: no start and goal can be placed")
        if "min_distance_m" not in m:
            r.add("mission.min_distance_m", "missing key (needed by placement = \"min-distance\")")

    v = tabs["vehicle"] or None
    if v:
        from acoplan.scenario import ALTITUDE_LIMIT_RANGES, VEHICLE_RANGES

        for k in _SECTIONS["vehicle"][0] + _SECTIONS["vehicle"][1]:
            if k in v:
                # the scenario loader's ranges: a value it refuses would skip every world (an outside sweep)
                lo, hi, _unit = {**VEHICLE_RANGES, **ALTITUDE_LIMIT_RANGES}[k]
                r.number(v[k], f"vehicle.{k}", lo=lo, hi=hi)
        agl = v.get("max_agl_m")
        if isinstance(agl, (int, float)) and not isinstance(agl, bool) and altitude is not None \
                and altitude.hi > agl:
            r.add("mission.altitude_m", f"high {altitude.hi:g} m is above the ceiling vehicle.max_agl_m = {agl:g} m: "
                                        "start or goal would be over it")
    if r.problems:
        raise FamilyError(*r.problems)
    h = hashlib.sha256(_canonical({"family": data, "generator": GENERATOR_VERSION}).encode()).hexdigest()
    return Family(
        name=name, description=desc, path=str(p.resolve()), content_hash=h, data=data, size_m=size,
        cell_m=w["cell_m"], kind=kind, base_m=base, count=count,
        height_m=height or Span(1.0, 1.0), width_m=width or Span(1.0, 1.0), pits=pits,
        pit_depth_m=pit_depth or Span(1.0, 1.0), pit_width_m=pit_width or Span(1.0, 1.0), keep_clear_m=keep,
        placement=placement, corners=corners, corner_margin_m=cmargin, min_distance_m=min_dist,
        edge_margin_m=emargin, altitude_m=altitude, clearance_m=clearance, attempts=int(attempts),
        vehicle=dict(v) if v else None, dem=dem, window_m=(size[0], size[1]) if raster else None,
        resample_m=resample, crs=crs, raster_bounds=rbounds, raster_geographic=geographic)


def _check_raster(r: "_Check", t: Mapping, family_path: Path, size):
    """The raster of a raster-window family: its path (absolute), options, bounds and whether it is
    geographic; the window must fit inside it. Reads the metadata only."""
    import os

    raw = t.get("dem")
    if not isinstance(raw, str) or not raw.strip():
        r.add("terrain.dem", f"expected the path of a raster file (relative to the family file), got {raw!r}"[:200])
        return None, None, None, None, False
    path = Path(raw).expanduser()
    if not path.is_absolute():
        path = family_path.resolve().parent / path
    path = Path(os.path.abspath(path))
    resample = r.number(t["resample_m"], "terrain.resample_m", positive=True, lo=0.01, hi=1e5) \
        if "resample_m" in t else None
    crs = t.get("crs")
    if crs is not None and (not isinstance(crs, str) or not crs.strip()):
        r.add("terrain.crs", f"expected a CRS as text (e.g. \"EPSG:32616\"), got {crs!r}"[:200])
        crs = None
    if not path.is_file():
        r.add("terrain.dem", f"no such file: {path}")
        return str(path), resample, crs, None, False
    try:
        import rasterio

        with rasterio.open(path) as ds:
            b = ds.bounds
            geographic = bool(ds.crs is not None and ds.crs.is_geographic)
            has_crs = ds.crs is not None
    except Exception as exc:  # rasterio raises its own errors for files it cannot read
        r.add("terrain.dem", f"{path} is not a raster rasterio can read: {exc}"[:300])
        return str(path), resample, crs, None, False
    if not has_crs and crs is None:
        r.add("terrain.dem", f"{path} has no CRS: give terrain.crs")
    bounds = (float(b.left), float(b.bottom), float(b.right), float(b.top))
    if size:
        wx, wy = _window_span(size[0], size[1], bounds, geographic)
        if wx >= bounds[2] - bounds[0] or wy >= bounds[3] - bounds[1]:
            r.add("terrain.window_m", f"a {size[0]:g} x {size[1]:g} m window does not fit inside the raster "
                                      f"({bounds[2] - bounds[0]:g} x {bounds[3] - bounds[1]:g} "
                                      f"{'degrees' if geographic else 'CRS units'})")
    return str(path), resample, crs, bounds, geographic


def _window_span(wx_m: float, wy_m: float, bounds, geographic: bool) -> tuple[float, float]:
    """The window's size in the raster's units (degrees at the raster's central latitude)."""
    if not geographic:
        return wx_m, wy_m
    lat = 0.5 * (bounds[1] + bounds[3])
    return wx_m / (111_320.0 * math.cos(math.radians(lat))), wy_m / 110_574.0


# ------------------------------------------------------------------------------------------ drawing

@dataclass(frozen=True)
class GeneratedWorld:
    index: int
    name: str
    data: dict          # the scenario table (Scenario.from_dict accepts it)
    attempt: int        # 1: the first draw worked
    text: str           # the scenario file


@dataclass(frozen=True)
class Skipped:
    index: int
    reason: str
    attempts: int


class _DrawFailed(Exception):
    pass


def _rng(family: Family, index: int):
    words = [int(family.content_hash[i:i + 8], 16) for i in range(0, 64, 8)]
    return np.random.default_rng(np.random.SeedSequence([*words, int(index)]))


def _r1(x: float) -> float:
    return round(float(x), 1)


def _ceil1(x: float) -> float:
    return math.ceil(round(float(x) * 10.0, 6)) / 10.0


def _endpoints_xy(family: Family, rng, extent=None) -> tuple[tuple, tuple, str]:
    X, Y = extent if extent is not None else (family.size_m[0], family.size_m[1])
    if family.placement == "opposite-corners":
        c = family.corners if family.corners != "any" else _CORNERS[int(rng.integers(0, 4))]
        mg = family.corner_margin_m
        pos = {"sw": (mg, mg), "ne": (X - mg, Y - mg), "se": (X - mg, mg), "nw": (mg, Y - mg)}
        a, b = c.split("-")
        return pos[a], pos[b], f"opposite corners {a.upper()} -> {b.upper()}"
    mg = family.edge_margin_m
    for _ in range(10_000):
        s = (float(rng.uniform(mg, X - mg)), float(rng.uniform(mg, Y - mg)))
        g = (float(rng.uniform(mg, X - mg)), float(rng.uniform(mg, Y - mg)))
        if math.hypot(g[0] - s[0], g[1] - s[1]) >= family.min_distance_m:
            return s, g, f"start and goal {math.hypot(g[0] - s[0], g[1] - s[1]):.0f} m apart"
    raise _DrawFailed(f"no start and goal {family.min_distance_m:g} m apart found in 10000 draws")


def _centre(family: Family, rng, keep_out) -> tuple[float, float]:
    X, Y = family.size_m[0], family.size_m[1]
    r = family.keep_clear_m
    for _ in range(_CENTRE_TRIES):
        x, y = float(rng.uniform(0.0, X)), float(rng.uniform(0.0, Y))
        if r <= 0 or all(math.hypot(x - px, y - py) >= r for px, py in keep_out):
            return x, y
    raise _DrawFailed(f"no hill or pit centre outside the keep-clear discs ({r:g} m around start and goal) in "
                      f"{_CENTRE_TRIES} draws")


def _draw(family: Family, rng) -> tuple[dict, str]:
    """One draw of a world: (scenario table, a short description). Raises _DrawFailed."""
    from acoplan.terrain import Terrain

    s_xy, g_xy, where = _endpoints_xy(family, rng)
    s_xy = (_r1(s_xy[0]), _r1(s_xy[1]))
    g_xy = (_r1(g_xy[0]), _r1(g_xy[1]))
    base = _r1(family.base_m.draw(rng))
    peaks = []
    n_hills = family.count.draw_int(rng)
    n_pits = family.pits.draw_int(rng)
    for sign, n, hs, ws in ((1.0, n_hills, family.height_m, family.width_m),
                            (-1.0, n_pits, family.pit_depth_m, family.pit_width_m)):
        for _ in range(n):
            x, y = _centre(family, rng, (s_xy, g_xy))
            peaks.append({"x_m": _r1(x), "y_m": _r1(y), "h_m": _r1(sign * hs.draw(rng)),
                          "sx_m": _r1(ws.draw(rng)), "sy_m": _r1(ws.draw(rng))})
    arr = np.array([[p["x_m"], p["y_m"], p["h_m"], p["sx_m"], p["sy_m"]] for p in peaks], dtype=float)
    terrain = Terrain(base, arr.reshape(-1, 5))
    top = family.size_m[2]
    clr = family.clearance_m
    ends = _place_ends(family, rng, terrain, (s_xy, g_xy), top)
    data = {
        "world": {"size_m": [float(s) for s in family.size_m],
                  "cell_m": family.cell_m if not isinstance(family.cell_m, list)
                  else [float(c) for c in family.cell_m]},
        "terrain": {"base_m": base, "peaks": peaks},
        "mission": {"start_m": ends[0], "goal_m": ends[1], "clearance_m": float(clr)},
    }
    if family.vehicle:
        data["vehicle"] = {k: float(v) for k, v in family.vehicle.items()}
    text = f"{n_hills} hills, {n_pits} pits, base {base:g} m; {where}"
    return data, text


def _draw_raster(family: Family, rng) -> tuple[dict, str]:
    """One draw of a raster window and a mission in it. Raises _DrawFailed."""
    from acoplan.terrain.raster import DemError, DemSpec, read_dem
    from acoplan.world import DEFAULT_MAX_NODES

    west, south, east, north = family.raster_bounds
    wx, wy = _window_span(family.window_m[0], family.window_m[1], family.raster_bounds, family.raster_geographic)
    cx = float(rng.uniform(west + 0.5 * wx, east - 0.5 * wx))
    cy = float(rng.uniform(south + 0.5 * wy, north - 0.5 * wy))
    nd = 6 if family.raster_geographic else 1  # 0.1 m either way
    win = [round(cx - 0.5 * wx, nd), round(cy - 0.5 * wy, nd), round(cx + 0.5 * wx, nd), round(cy + 0.5 * wy, nd)]
    key = "bounds_lonlat" if family.raster_geographic else "bounds"
    spec = DemSpec(family.dem, resample_m=family.resample_m, crs=family.crs, **{key: tuple(win)})
    cell = family.cell_m if not isinstance(family.cell_m, list) else [float(c) for c in family.cell_m]
    cell3 = (cell, cell, cell) if not isinstance(cell, list) else tuple(cell)
    top = family.size_m[2]
    try:
        dw = read_dem(spec, cell3, top, DEFAULT_MAX_NODES)
    except DemError as exc:
        raise _DrawFailed("; ".join(f"{k}: {m}" for k, m in exc.problems)[:300]) from None
    terrain = dw.terrain
    X, Y = float(dw.size_xy[0]), float(dw.size_xy[1])
    s_xy, g_xy, where = _endpoints_xy(family, rng, (X, Y))
    s_xy = (_r1(s_xy[0]), _r1(s_xy[1]))
    g_xy = (_r1(g_xy[0]), _r1(g_xy[1]))
    ends = _place_ends(family, rng, terrain, (s_xy, g_xy), top)
    terrain_tab = {"dem": family.dem, key: win}
    if family.resample_m is not None:
        terrain_tab["resample_m"] = float(family.resample_m)
    if family.crs is not None:
        terrain_tab["crs"] = family.crs
    data = {"world": {"cell_m": cell, "top_m": float(top)}, "terrain": terrain_tab,
            "mission": {"start_m": ends[0], "goal_m": ends[1], "clearance_m": float(family.clearance_m)}}
    if family.vehicle:
        data["vehicle"] = {k: float(v) for k, v in family.vehicle.items()}
    lo, hi = float(terrain.posts_z.min()), float(terrain.posts_z.max())
    return data, f"window {win} ({key}), relief {lo:.0f}-{hi:.0f} m; {where}"


def _place_ends(family: Family, rng, terrain, xys, top) -> list:
    """Start and goal altitudes above the terrain below them (rounded up to 0.1 m). Raises _DrawFailed."""
    clr = family.clearance_m
    ends = []
    for what, (x, y) in zip(("start", "goal"), xys):
        alt = family.altitude_m.draw(rng)
        h = float(terrain.height(np.array([x]), np.array([y]))[0])
        z = _ceil1(h + alt)
        if z > top:
            raise _DrawFailed(f"{what} at ({x:g}, {y:g}): terrain {h:.1f} m + altitude {alt:.1f} m is above the "
                              f"world's top ({top:g} m)")
        if z < 0.0:
            raise _DrawFailed(f"{what} at ({x:g}, {y:g}): terrain {h:.1f} m + altitude {alt:.1f} m is below the "
                              f"world's floor (0 m)")
        c = float(terrain.clearance(np.array([[x, y, z]]), cap_m=max(2 * clr, 1.0))[0])
        if c < clr:
            raise _DrawFailed(f"{what} at ({x:g}, {y:g}, {z:g}): {c:.1f} m from the terrain (a steep slope), "
                              f"closer than the clearance {clr:g} m")
        ends.append([x, y, z])
    return ends


def generate(family: Family, indices) -> tuple[list[GeneratedWorld], list[Skipped]]:
    """The worlds ``indices`` of a family (deterministic), and those that could not be placed."""
    from acoplan import Scenario, ScenarioError

    worlds, skipped = [], []
    for i in indices:
        rng = _rng(family, i)
        reason = ""
        for attempt in range(1, family.attempts + 1):
            try:
                data, what = (_draw_raster if family.kind == "raster-window" else _draw)(family, rng)
            except _DrawFailed as exc:
                reason = str(exc)
                continue
            name = family.world_name(i)
            data = {"name": name,
                    "description": (f"World {i} of the family {family.name!r} (family content hash "
                                    f"{family.short_hash}, generator version {GENERATOR_VERSION}, draw {attempt}): "
                                    f"{what}. Generated by benchmarks.families; run it alone with "
                                    f"python -m benchmarks.run <this file>."),
                    **data}
            try:  # the loader's own validation: start and goal inside the world and clear of the terrain
                Scenario.from_dict(data, source=f"{family.path}#{i}" if family.kind == "peaks"
                                   else str(Path(family.path).parent / f"{name}.toml"))
            except ScenarioError as exc:
                reason = "; ".join(exc.problems)[:500] or str(exc)
                continue
            worlds.append(GeneratedWorld(i, name, data, attempt, scenario_toml(data)))
            break
        else:
            skipped.append(Skipped(i, reason or "no draw succeeded", family.attempts))
    return worlds, skipped


# ------------------------------------------------------------------------------------------ writing

def _toml_str(s: str) -> str:
    out = []
    for ch in s:
        o = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif o < 0x20 or o == 0x7F:
            out.append(f"\\u{o:04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_num(x) -> str:
    if isinstance(x, bool):
        raise TypeError("a boolean is not a number here")
    if isinstance(x, int):
        return str(x)
    f = float(x)
    if not math.isfinite(f):
        raise ValueError(f"non-finite number {f}")
    return repr(f)


def _toml_val(v) -> str:
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_val(x)}" for k, x in v.items()) + " }"
    return _toml_num(v)


def scenario_toml(data: Mapping) -> str:
    """A scenario table as the text of a scenario file (the keys of acoplan's scenario files)."""
    lines = [f"name = {_toml_str(data['name'])}", f"description = {_toml_str(data.get('description', ''))}"]
    for sec in ("world", "terrain", "mission", "vehicle"):
        if sec not in data:
            continue
        lines.append(f"[{sec}]")
        for k, v in data[sec].items():
            if k == "peaks":
                if not v:
                    lines.append("peaks = []")
                    continue
                lines.append("peaks = [")
                lines += [f"  {_toml_val(p)}," for p in v]
                lines.append("]")
            else:
                lines.append(f"{k} = {_toml_val(v)}")
    return "\n".join(lines) + "\n"


def worlds_dir(out_dir: str | Path, family: Family) -> Path:
    return Path(out_dir) / "worlds" / f"{family.slug}-{family.short_hash}"


def write_worlds(out_dir: str | Path, family: Family, worlds: list[GeneratedWorld]) -> list[Path]:
    """Write each world as a scenario file (and the family file beside them); unchanged files are kept."""
    from .store import write_text_atomic

    d = worlds_dir(out_dir, family)
    d.mkdir(parents=True, exist_ok=True)
    fam_copy = d / "family.toml"
    src = Path(family.path).read_text(encoding="utf-8")
    if not fam_copy.is_file() or fam_copy.read_text(encoding="utf-8") != src:
        write_text_atomic(fam_copy, src)
    paths = []
    for w in worlds:
        p = d / f"{family.slug}-{w.index}.toml"
        try:
            same = p.read_text(encoding="utf-8") == w.text
        except OSError:
            same = False
        if not same:
            write_text_atomic(p, w.text)
        paths.append(p)
    return paths
