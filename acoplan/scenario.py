"""Scenario files: world box, peak-model terrain, mission and vehicle.

A scenario is a TOML file (the keys are a public interface)::

    name = "simple"
    description = "..."
    [world]
    size_m = [10000.0, 10000.0, 2000.0]
    cell_m = 100.0                # or [dx, dy, dz]
    [terrain]
    base_m = 0.0                  # optional, default 0
    peaks = [ { x_m = 2500.0, y_m = 3000.0, h_m = 1200.0, sx_m = 800.0, sy_m = 900.0 } ]
    [mission]
    start_m = [300.0, 300.0, 200.0]
    goal_m = [9700.0, 9700.0, 250.0]
    clearance_m = 50.0
    [vehicle]                     # optional table, defaults below
    v_max_mps = 20.0
    a_max_mps2 = 4.0
    min_turn_radius_m = 200.0
    # optional altitude limits (absent: no limit)
    # max_agl_m = 120.0           # ceiling above ground level, z - h(x, y)
    # max_climb_mps = 5.0         # vertical speed up
    # max_sink_mps = 3.0          # vertical speed down

A DEM world takes its terrain from a GeoTIFF (any raster GDAL reads, any CRS;
see docs/raster.md)::

    [world]
    cell_m = [100.0, 100.0, 25.0]
    top_m = 1500.0                # top of the flight volume, m above mean sea level
    [terrain]
    dem = "../dem/jacksboro_fault_dem.tif"   # relative to the scenario file
    bounds_lonlat = [-84.328, 36.493, -84.2125, 36.586]   # or bounds = [...] in the raster's CRS
    resample_m = 80.0
    # band = 1, crs = "EPSG:32616", fill_nodata = false, sea_surface = true
    [mission]
    start_lonlat_alt = [-84.31598, 36.51791, 567.0]       # or start_m = [x, y, z]
    goal_lonlat_alt = [-84.22004, 36.57789, 443.0]
    clearance_m = 50.0

Its world's x/y origin is the window's south-west corner and its x/y extent the
window's; z is metres above mean sea level, the box [0, top_m]. ``[geo]``
(``origin_lat_deg``, ``origin_lon_deg``, WGS 84) places a peak world on the
Earth; a DEM world's frame comes from the raster. With a frame, the mission
may give ``start_lonlat_alt`` / ``goal_lonlat_alt`` (longitude and latitude in
degrees WGS 84, altitude in metres AMSL) instead of ``start_m`` / ``goal_m``.

``[world]``, ``[terrain]`` and ``[mission]`` are required. ``terrain.peaks``
is optional and defaults to no peaks (flat ground at ``base_m``, a legitimate
world); ``name`` defaults to the file's stem and ``description`` to "".

Every problem with a file is a :class:`ScenarioError` that names the file and
the key. Problems are collected: a file with three mistakes gets one error
listing all three, one per line (``ScenarioError.problems``). Unknown keys are
errors too: a misspelt key must not be dropped.

Limits
------
The file is user input, so every number is range-checked at load. The limits
only refuse absurd values (the memory guard for grids lives in the planners):

* ``world.size_m[i]``: in (0, 1e6] m (1000 km).
* ``world.cell_m[i]``: > 0, at most ``size_m[i]`` and at least
  ``size_m[i] / 1e5`` (at most 100 000 cells per axis).
* ``terrain.base_m``: abs(base_m) <= 1e5 m.
* ``terrain.peaks``: at most 10 000 peaks. Per peak: abs(x_m), abs(y_m) <= 1e7 m;
  abs(h_m) <= 1e5 m (a negative h_m is a pit); sx_m, sy_m in [1, 1e7] m.
* A peak must be near enough the world to matter: one whose largest
  contribution to the height anywhere over the world's x/y footprint,
  abs(h) * exp(-(dx/sx)^2 - (dy/sy)^2) with (dx, dy) the distance from its
  centre to the footprint rectangle, is below 1e-6 m has no effect and is
  refused (it is a wrong position or unit), not silently dropped.
* ``mission.start_m``, ``mission.goal_m``: finite, then inside the world and
  clear of the terrain (:meth:`Scenario.validate`).
* ``mission.clearance_m``: in [0, 1e4] m.
* ``vehicle.v_max_mps`` in [1e-3, 1000] m/s, ``vehicle.a_max_mps2`` in
  [1e-3, 1000] m/s^2, ``vehicle.min_turn_radius_m`` in [1e-3, 1e6] m;
  optional ``vehicle.max_agl_m`` in [1e-3, 1e5] m and not below
  ``mission.clearance_m``, ``vehicle.max_climb_mps`` and ``max_sink_mps`` in
  [1e-3, 1000] m/s. Start and goal must be under the ceiling.
* DEM worlds: ``world.top_m`` in (0, 1e5] m; ``terrain.bounds`` and
  ``bounds_lonlat`` 4 finite numbers (west, south, east, north); ``band`` an
  integer >= 1; ``resample_m`` in [0.01, 1e5] m; ``crs`` a projected CRS in
  metres; the window inside the raster, without nodata posts (unless
  ``fill_nodata``), at most :data:`acoplan.terrain.raster.MAX_POSTS` posts and a
  grid of at most ``acoplan.world.DEFAULT_MAX_NODES`` nodes.
* ``geo.origin_lat_deg`` in [-89, 89], ``geo.origin_lon_deg`` in [-180, 180];
  ``*_lonlat_alt``: longitude in [-180, 180], latitude in [-90, 90], altitude finite.
* ``name``: non-empty, at most 200 characters, no control characters;
  ``description``: at most 20 000 characters.

Booleans are not numbers; integers are accepted where numbers are.

Before the TOML parser sees a file it is bounded and pre-scanned, because
``tomllib`` is slow or crashes on some small hostile inputs: files larger than
:data:`MAX_FILE_BYTES` (1 MiB; the bundled scenarios are 3-5 KB) are refused
unread, and outside strings and comments the text may not nest ``[``/``{``
deeper than :data:`MAX_NESTING` (16; a scenario needs 2), hold a dotted key
of more than :data:`MAX_KEY_PARTS` parts (32; a scenario needs 2; tomllib is
quadratic in it) or a run of more than :data:`MAX_DIGITS` digits (100; no
float needs more than 17 significant digits). Such files are refused naming
the line.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
import reprlib
import stat
import tomllib
import unicodedata
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .geo import GeoFrame
from .paths import scenario_names, scenarios_dir
from .terrain import Terrain, TerrainModel
from .terrain.raster import DemError, DemSpec, RasterTerrain, metric_crs_problem, read_dem

__all__ = ["Scenario", "ScenarioError", "Peak", "World", "Vehicle", "MAX_FILE_BYTES"]

# -- limits (see the module docstring) ------------------------------------------------------------
MAX_FILE_BYTES = 1 << 20
MAX_NESTING = 16
MAX_KEY_PARTS = 32
MAX_DIGITS = 100
MAX_PROBLEMS = 100  # listed in one error; the rest are counted

MAX_WORLD_M = 1e6
MAX_CELLS_PER_AXIS = 100_000
MAX_ABS_HEIGHT_M = 1e5
MAX_ABS_PEAK_XY_M = 1e7
PEAK_WIDTH_RANGE_M = (1.0, 1e7)
MIN_PEAK_EFFECT_M = 1e-6
MAX_PEAKS = 10_000
MAX_CLEARANCE_M = 1e4
VEHICLE_RANGES = {  # key: (lowest, highest, unit)
    "v_max_mps": (1e-3, 1000.0, "m/s"),
    "a_max_mps2": (1e-3, 1000.0, "m/s^2"),
    "min_turn_radius_m": (1e-3, 1e6, "m"),
}
ALTITUDE_LIMIT_RANGES = {  # the optional vehicle limits: key: (lowest, highest, unit)
    "max_agl_m": (1e-3, 1e5, "m"),
    "max_climb_mps": (1e-3, 1000.0, "m/s"),
    "max_sink_mps": (1e-3, 1000.0, "m/s"),
}
MAX_NAME_CHARS = 200
MAX_DESCRIPTION_CHARS = 20_000


class ScenarioError(ValueError):
    """A scenario file (or dict) is malformed.

    ``problems`` is a tuple of strings, one per problem found, each of the form
    ``"<file>: <key>: <what>"``; the message lists them one per line (the first
    line is the first problem). ``omitted`` counts problems found beyond the
    :data:`MAX_PROBLEMS` listed.
    """

    def __init__(self, *problems: str, omitted: int = 0):
        probs = tuple(str(p) for p in problems) or ("invalid scenario",)
        super().__init__(*probs)
        self.problems = probs
        self.omitted = int(omitted)

    def __str__(self) -> str:
        lines = list(self.problems)
        if self.omitted:
            lines.append(f"(and {self.omitted} more problems not listed)")
        return "\n".join(lines)


class _ScenarioTypeError(ScenarioError, TypeError):
    """An argument of the wrong type: both a ScenarioError and a TypeError."""


@dataclass(frozen=True)
class Peak:
    x_m: float
    y_m: float
    h_m: float
    sx_m: float
    sy_m: float


@dataclass(frozen=True)
class World:
    size_m: tuple[float, float, float]
    cell_m: tuple[float, float, float]


@dataclass(frozen=True)
class Vehicle:
    """What the vehicle can fly. The altitude limits are optional: None means no limit.

    ``max_agl_m`` is a ceiling above ground level (z - h(x, y) <= max_agl_m, measured
    vertically, as the legal limits are); ``max_climb_mps`` / ``max_sink_mps`` bound the
    vertical speed up / down. The ceiling binds every planner and check; the rates bind the
    refined trajectory (a planner's path has no time)."""

    v_max_mps: float = 20.0
    a_max_mps2: float = 4.0
    min_turn_radius_m: float = 200.0
    max_agl_m: float | None = None
    max_climb_mps: float | None = None
    max_sink_mps: float | None = None

    def to_dict(self) -> dict:
        """The file's keys; absent limits are left out (TOML has no null)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


_TOP_KEYS = ("name", "description", "world", "terrain", "mission", "vehicle", "geo")
_SECTION_KEYS = {  # section: (required keys, optional keys) of a peak world
    "world": (("size_m", "cell_m"), ()),
    "terrain": ((), ("base_m", "peaks")),
    "mission": (("start_m", "goal_m", "clearance_m"), ()),
    "vehicle": (("v_max_mps", "a_max_mps2", "min_turn_radius_m"), ("max_agl_m", "max_climb_mps", "max_sink_mps")),
    "geo": (("origin_lat_deg", "origin_lon_deg"), ()),
}
_OPTIONAL_SECTIONS = ("vehicle", "geo")
# a DEM world's sections where they differ
_DEM_KEYS = ("bounds", "bounds_lonlat", "band", "resample_m", "crs", "fill_nodata", "sea_surface")
_DEM_SECTION_KEYS = {
    "world": (("cell_m", "top_m"), ()),
    "terrain": (("dem",), _DEM_KEYS),
}
MAX_TOP_M = 1e5
RESAMPLE_RANGE_M = (0.01, 1e5)
MAX_BAND = 100_000
_PEAK_KEYS = ("x_m", "y_m", "h_m", "sx_m", "sy_m")
_BAD = object()  # a value that failed its check (the problem is already recorded)


# -- safe display of arbitrary (hostile) values ---------------------------------------------------
class _Repr(reprlib.Repr):
    def __init__(self):
        super().__init__()
        self.maxlevel = 3
        self.maxstring = 60
        self.maxother = 60
        self.maxlist = self.maxtuple = self.maxdict = self.maxset = 6

    def repr_int(self, x, level):
        if x.bit_length() > 200:  # repr() of a huge int is slow, or refused past 4300 digits
            return f"<an integer of {_int_digits(x)} digits>"
        return repr(x)


_REPR = _Repr()


def _int_digits(x: int) -> int:
    return max(1, int(abs(x).bit_length() * 0.30102999566398) + 1)


def _metres(x: float) -> str:
    """A distance for a message: 0.1 m steps, with the digits that tell a shortfall below 5 cm from none
    (a start at the clearance but for rounding said 'closer ... by 0.0 m')."""
    x = float(x)
    return f"{x:.1f}" if abs(x) >= 0.05 or x == 0.0 else f"{x:.2g}"


def _show(val: Any) -> str:
    """A short repr of any value; never raises, never huge."""
    try:
        if isinstance(val, int) and not isinstance(val, bool) and val.bit_length() > 200:
            return f"<an integer of {_int_digits(int(val))} digits>"
        return _REPR.repr(val)
    except Exception:  # a hostile __repr__
        return f"<{type(val).__name__} object>"


def _fmt(x: float) -> str:
    return f"{x:g}"


# -- collected checks ------------------------------------------------------------------------------
class _Checker:
    """Typed access to a parsed table; problems are collected, each naming source and key."""

    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []
        self.omitted = 0

    def add(self, key: str, msg: str) -> None:
        if len(self.problems) < MAX_PROBLEMS:
            self.problems.append(f"{self.source}: {key}: {msg}")
        else:
            self.omitted += 1

    @property
    def count(self) -> int:
        return len(self.problems) + self.omitted

    def error(self) -> ScenarioError:
        return ScenarioError(*self.problems, omitted=self.omitted)

    def check_keys(self, data: Mapping, required, optional, where: str) -> None:
        prefix = f"{where}." if where else ""
        allowed = set(required) | set(optional)
        unknown = [k for k in data if not (isinstance(k, str) and k in allowed)]
        for k in sorted(unknown, key=_show)[:MAX_PROBLEMS]:
            name = k if isinstance(k, str) and len(k) <= 80 else _show(k)
            close = difflib.get_close_matches(k, sorted(allowed), n=1) if isinstance(k, str) and len(k) <= 80 else []
            hint = f"did you mean {close[0]}? " if close else ""
            self.add(prefix + name, f"unknown key ({hint}allowed here: {', '.join(sorted(allowed))})")
        self.omitted += max(0, len(unknown) - MAX_PROBLEMS)
        for k in required:
            if k not in data:
                self.add(prefix + k, "missing key")

    def number(self, val: Any, key: str, *, lo: float | None = None, hi: float | None = None,
               positive: bool = False, nonneg: bool = False, unit: str = "m", note: str = "") -> Any:
        """``val`` as a finite float in range, or ``_BAD`` (and a recorded problem)."""
        if isinstance(val, (bool, np.bool_)) or not isinstance(val, (int, float, np.integer, np.floating)):
            self.add(key, f"expected a number, got {_show(val)}")
            return _BAD
        if isinstance(val, (int, np.integer)):
            val = int(val)
            if not -1e308 <= val <= 1e308:  # exact int/float comparison: no OverflowError
                self.add(key, f"must be finite, got {_show(val)} (too large for a float)")
                return _BAD
        try:
            x = float(val)
        except (OverflowError, ValueError, TypeError):
            self.add(key, f"expected a number, got {_show(val)}")
            return _BAD
        if not math.isfinite(x):
            self.add(key, f"must be finite, got {x}")
            return _BAD
        if positive and x <= 0:
            self.add(key, f"must be positive, got {x}")
            return _BAD
        if nonneg and x < 0:
            self.add(key, f"must be non-negative, got {x}")
            return _BAD
        tail = f" ({note})" if note else ""
        if lo is not None and x < lo:
            self.add(key, f"must be at least {_fmt(lo)} {unit}{tail}, got {x}")
            return _BAD
        if hi is not None and x > hi:
            self.add(key, f"must be at most {_fmt(hi)} {unit}{tail}, got {x}")
            return _BAD
        return x

    def vector(self, val: Any, key: str, **kw) -> Any:
        """A list of 3 checked numbers as a tuple, or ``_BAD``."""
        if not isinstance(val, (list, tuple)) or len(val) != 3:
            self.add(key, f"expected a list of 3 numbers, got {_show(val)}")
            return _BAD
        out = tuple(self.number(v, f"{key}[{i}]", **kw) for i, v in enumerate(val))
        return _BAD if any(v is _BAD for v in out) else out


# -- reading and pre-scanning a file -----------------------------------------------------------------
# Strings and comments, so that the scan below sees only the TOML structure. An
# unterminated string runs to the end of its line (multi-line: of the file),
# which keeps the regex linear; tomllib refuses such a file anyway.
_STRINGS_AND_COMMENTS = re.compile(
    r'"""(?:[^"\\]|\\[\s\S]|""?(?!"))*(?:"{3,5}|\\?\Z)'
    r"|'''(?:[^']|''?(?!'))*(?:'{3,5}|\Z)"
    r'|"(?:[^"\\\n]|\\[^\n])*(?:"|\\?(?=\n)|\\?\Z)'
    r"|'[^'\n]*(?:'|(?=\n)|\Z)"
    r"|#[^\n]*"
)
_LONG_DIGITS = re.compile(r"[0-9_]{%d,}" % (MAX_DIGITS + 1))
_B = {c: ord(c) for c in "[]{}=,.\n"}


def _blank(m: re.Match) -> str:
    s = m.group()
    if s[0] == "#":
        return ""
    return "S" + "\n" * s.count("\n")  # keep line numbers


def _prescan(text: str, src: str) -> list[str]:
    """Problems with the TOML structure that would make tomllib slow or crash."""
    code = _STRINGS_AND_COMMENTS.sub(_blank, text)
    raw = code.encode("utf-8", "replace")
    b = np.frombuffer(raw, dtype=np.uint8)
    problems = []

    def line_of(offset: int) -> int:
        return raw.count(b"\n", 0, int(offset)) + 1

    if b.size == 0:
        return problems
    # nesting of [ and { (table headers count too: [[peaks]] is 2)
    step = (b == _B["["]).astype(np.int32) + (b == _B["{"]) - (b == _B["]"]) - (b == _B["}"])
    depth = np.cumsum(step, dtype=np.int32)
    if int(depth.max()) > MAX_NESTING:
        at = int(np.argmax(depth > MAX_NESTING))
        problems.append(f"{src}: line {line_of(at)}: arrays or tables nested more than {MAX_NESTING} deep "
                        f"(a scenario needs 2)")
    # dotted keys: dots between two delimiters (= , [ ] { } newline); a number has at most one
    dots = np.flatnonzero(b == _B["."])
    if dots.size > MAX_KEY_PARTS - 1:
        delim = np.zeros(b.size, dtype=bool)
        for c in "[]{}=,\n":
            delim |= b == _B[c]
        seg = np.cumsum(delim, dtype=np.int32)[dots]
        counts = np.bincount(seg)
        worst = int(np.argmax(counts))
        if counts[worst] > MAX_KEY_PARTS - 1:
            at = int(dots[np.searchsorted(seg, worst)])
            problems.append(f"{src}: line {line_of(at)}: a dotted key of {int(counts[worst]) + 1} parts "
                            f"(the limit is {MAX_KEY_PARTS}; scenario keys have at most 2)")
    m = _LONG_DIGITS.search(code)
    if m:
        at = len(code[: m.start()].encode("utf-8", "replace"))
        n = sum(c.isdigit() for c in m.group())
        problems.append(f"{src}: line {line_of(at)}: a number of {n} digits (the limit is {MAX_DIGITS}; "
                        f"a float has at most 17 significant digits)")
    return problems


def _read_scenario_text(path: Path, src: str, limit: int) -> str:
    """The file's text: a regular file of at most ``limit`` bytes, UTF-8."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except (FileNotFoundError, NotADirectoryError):
        raise ScenarioError(f"{src}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{src}: is a directory, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{src}: cannot read: {exc.strerror or exc}") from None
    except ValueError as exc:  # e.g. an embedded NUL
        raise ScenarioError(f"{src}: not a usable path: {exc}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ScenarioError(f"{src}: is a directory, not a scenario file")
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError(f"{src}: not a regular file")
        if st.st_size > limit:
            raise ScenarioError(f"{src}: file is {st.st_size} bytes, larger than the limit of {limit} bytes "
                                f"(a scenario file is a few KB)")
        with os.fdopen(fd, "rb", closefd=True) as fh:
            fd = -1
            data = fh.read(limit + 1)
    except OSError as exc:
        raise ScenarioError(f"{src}: cannot read: {exc.strerror or exc}") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > limit:  # grew after fstat
        raise ScenarioError(f"{src}: file is more than {limit} bytes, the limit (a scenario file is a few KB)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(
            f"{src}: not valid TOML: not UTF-8 text ({exc.reason} at byte {exc.start}, line {line})"
        ) from None


_DEM_LINE = re.compile(r"^\s*dem\s*=", re.MULTILINE)


def _is_dem_file(path: Path) -> bool:
    """Does a (bundled, small) scenario file take its terrain from a DEM?"""
    try:
        return bool(_DEM_LINE.search(path.read_text(encoding="utf-8", errors="replace")[:MAX_FILE_BYTES]))
    except OSError:
        return False


def _is_bare_name(text: str) -> bool:
    return "/" not in text and "\\" not in text and not text.lower().endswith(".toml")


@dataclass(frozen=True)
class Scenario:
    """A planning problem. Build with :meth:`load` or :meth:`from_dict`."""

    name: str
    world: World
    base_m: float
    peaks: tuple[Peak, ...]
    start_m: tuple[float, float, float]
    goal_m: tuple[float, float, float]
    clearance_m: float
    vehicle: Vehicle = Vehicle()
    description: str = ""
    source: str = "<memory>"
    #: a terrain given in code (:meth:`with_terrain`) instead of the file's peaks
    terrain_model: TerrainModel | None = field(default=None, compare=False, repr=False)
    #: a DEM world's raster (``[terrain] dem = ...``); its terrain is :attr:`terrain`
    dem: DemSpec | None = None
    #: the world's place on the Earth (``[geo]`` of a peak world; from the raster for a DEM world)
    geo: GeoFrame | None = None
    #: the loaded DEM terrain (carried by copies, so they need not read the raster again)
    _raster: RasterTerrain | None = field(default=None, compare=False, repr=False)

    # -- construction -------------------------------------------------------------
    @classmethod
    def load(cls, name_or_path: str | os.PathLike, *, max_bytes: int | None = None) -> "Scenario":
        """Load a bundled scenario by name, or a TOML file by path.

        A *bare name*, with no path separator (``/`` or ``\\``) and not ending
        in ``.toml``, always means the bundled scenario
        ``data/scenarios/NAME.toml``, even if a file of that name exists in the
        current directory: ``Scenario.load("simple")``. Anything else is a
        path, relative to the current directory: ``"./simple"``,
        ``"my.toml"``, ``"runs/x.toml"``. The rule is applied to the text of
        the argument, a ``str`` or an ``os.PathLike`` alike (so
        ``Path("simple")`` is the bundled scenario too; ``Path.cwd() / "simple"``
        is the local file). An unknown bare name is an error that lists the
        known names.

        The file must be a regular UTF-8 file of at most ``max_bytes`` bytes
        (default :data:`MAX_FILE_BYTES`, 1 MiB); it is pre-scanned for
        structure that would make the TOML parser slow or crash, then parsed
        and checked by :meth:`from_dict`. Every problem is a
        :class:`ScenarioError` naming the file (and key or line); an argument
        that is neither a str nor a path raises one that is also a
        ``TypeError``.
        """
        limit = MAX_FILE_BYTES if max_bytes is None else max_bytes
        if isinstance(limit, bool) or not isinstance(limit, int) or limit <= 0:
            raise _ScenarioTypeError(f"Scenario.load: max_bytes must be a positive int, got {_show(max_bytes)}")
        if isinstance(name_or_path, os.PathLike):
            try:
                text = os.fsdecode(os.fspath(name_or_path))
            except Exception as exc:
                raise _ScenarioTypeError(f"Scenario.load: name_or_path: os.fspath() failed: {exc}") from None
        elif isinstance(name_or_path, str):
            text = name_or_path
        else:
            raise _ScenarioTypeError(
                f"Scenario.load: name_or_path must be a scenario name (str) or a path (str or os.PathLike), "
                f"got {type(name_or_path).__name__} {_show(name_or_path)}"
            )
        if not text.strip():
            raise ScenarioError(f"Scenario.load: name_or_path: empty scenario name {_show(text)}")
        path = cls._bundled_path(text) if _is_bare_name(text) else Path(text)
        src = str(path)
        text = _read_scenario_text(path, src, limit)
        problems = _prescan(text, src)
        if problems:
            raise ScenarioError(*problems)
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            hint = " (the file starts with a byte-order mark: save it as UTF-8 without BOM)" \
                if text.startswith("\ufeff") else ""
            raise ScenarioError(f"{src}: not valid TOML: {exc}{hint}") from None
        except Exception as exc:  # RecursionError, int digit limit, MemoryError: refused by the pre-scan
            raise ScenarioError(f"{src}: cannot parse the TOML: {type(exc).__name__}: {_show(str(exc))}") from None
        return cls.from_dict(data, source=src)

    @staticmethod
    def _bundled_path(name: str) -> Path:
        try:
            known = scenario_names()
            if name in known:
                return scenarios_dir() / f"{name}.toml"
        except (OSError, ValueError) as exc:  # no data directory (FileNotFoundError is an OSError)
            raise ScenarioError(f"{_show(name)}: cannot look up bundled scenarios: {exc}") from None
        plain = len(name) <= 80 and name.isprintable()
        shown = name if plain else _show(name)
        example = f", e.g. ./{name}" if plain else ""
        # the peak worlds first, then those over a real elevation model
        dem = [k for k in known if _is_dem_file(scenarios_dir() / f"{k}.toml")]
        names = ", ".join(k for k in known if k not in dem)
        if dem:
            names += f"; over real terrain (a DEM): {', '.join(dem)}"
        raise ScenarioError(
            f"{shown}: no such scenario (known names: {names}; or give a path to a .toml file: "
            f"a path contains '/' or ends in .toml{example})"
        )

    @classmethod
    def from_dict(cls, data: Mapping, source: str = "<dict>") -> "Scenario":
        """Validate a parsed scenario table (same keys as the TOML file).

        All problems found are collected into one :class:`ScenarioError`
        (``.problems``); start and goal are checked against the world and the
        terrain (:meth:`validate`) only once the world, terrain and mission
        numbers are sound. ``terrain.peaks`` is optional (default: no peaks).
        See the module docstring for the accepted ranges.
        """
        if not isinstance(source, str):
            try:
                source = os.fsdecode(source) if isinstance(source, (os.PathLike, bytes)) else _show(source)
            except Exception:
                source = _show(source)
        if not isinstance(data, Mapping):
            raise _ScenarioTypeError(
                f"{source}: expected a table (mapping) at top level, got {type(data).__name__} {_show(data)} "
                f"(Scenario.from_dict(data): data must be a mapping such as tomllib.load returns)"
            )
        r = _Checker(source)
        r.check_keys(data, (), _TOP_KEYS, "")
        t_raw = data.get("terrain")
        is_dem = isinstance(t_raw, Mapping) and "dem" in t_raw
        tabs: dict[str, Mapping | None] = {}
        for sec, (required, optional) in _SECTION_KEYS.items():
            tabs[sec] = None
            if sec not in data:
                if sec not in _OPTIONAL_SECTIONS:
                    r.add(sec, "missing section")
                continue
            val = data[sec]
            if not isinstance(val, Mapping):
                r.add(sec, f"expected a table, got {type(val).__name__} {_show(val)}")
                continue
            if is_dem and sec in _DEM_SECTION_KEYS:
                required, optional = _DEM_SECTION_KEYS[sec]
            shown = cls._misplaced_keys(r, sec, val, is_dem)
            if sec == "mission":  # a point is given in metres or, with a geographic frame, in lon/lat/alt
                optional = ("start_m", "goal_m", "start_lonlat_alt", "goal_lonlat_alt")
                required = tuple(k for k in required if not (k in ("start_m", "goal_m") and
                                                              k.replace("_m", "_lonlat_alt") in val))
                for k in ("start", "goal"):
                    if f"{k}_m" in val and f"{k}_lonlat_alt" in val:
                        r.add(f"mission.{k}_lonlat_alt", f"give mission.{k}_m or mission.{k}_lonlat_alt, not both")
            r.check_keys(shown, required, optional, sec)
            tabs[sec] = val
        if is_dem and tabs["geo"] is not None:
            r.add("geo", "a DEM world's geographic frame comes from its raster: remove [geo]")

        name = data.get("name", Path(source).stem or "scenario")
        if "name" in data:
            if not isinstance(name, str) or not name:
                r.add("name", f"expected a non-empty string, got {_show(name)}")
            elif len(name) > MAX_NAME_CHARS:
                r.add("name", f"longer than {MAX_NAME_CHARS} characters ({len(name)})")
            elif any(unicodedata.category(c)[0] == "C" for c in name):
                r.add("name", f"contains control characters: {_show(name)}")
        desc = data.get("description", "")
        if not isinstance(desc, str):
            r.add("description", f"expected a string, got {_show(desc)}")
        elif len(desc) > MAX_DESCRIPTION_CHARS:
            r.add("description", f"longer than {MAX_DESCRIPTION_CHARS} characters ({len(desc)})")

        # a part is sound when it adds no problem; the geometry checks need world, terrain, mission
        world = _BAD
        top = _BAD
        w = tabs["world"]
        if w is not None:
            n0 = r.count
            size = cell = _BAD
            if "size_m" in w and not is_dem:
                size = r.vector(w["size_m"], "world.size_m", positive=True, hi=MAX_WORLD_M, note="1000 km")
            if is_dem and "top_m" in w:
                top = r.number(w["top_m"], "world.top_m", positive=True, hi=MAX_TOP_M)
            if "cell_m" in w:
                raw = w["cell_m"]
                if isinstance(raw, (list, tuple)):
                    cell = r.vector(raw, "world.cell_m", positive=True)
                else:
                    c = r.number(raw, "world.cell_m", positive=True)
                    cell = _BAD if c is _BAD else (c, c, c)
            if size is not _BAD and cell is not _BAD:
                for i, axis in enumerate("xyz"):
                    if cell[i] > size[i]:
                        r.add("world.cell_m", f"cell edge along {axis} ({cell[i]}) exceeds world.size_m[{i}] "
                                              f"({size[i]})")
                    elif cell[i] * MAX_CELLS_PER_AXIS < size[i]:
                        r.add("world.cell_m", f"cell edge along {axis} ({cell[i]}) is finer than "
                                              f"world.size_m[{i}] / {MAX_CELLS_PER_AXIS} "
                                              f"({size[i] / MAX_CELLS_PER_AXIS:g}): more than "
                                              f"{MAX_CELLS_PER_AXIS} cells per axis")
            if r.count == n0 and size is not _BAD and cell is not _BAD:
                world = World(size_m=size, cell_m=cell)
            if is_dem and r.count == n0 and cell is not _BAD and top is not _BAD:
                world = (cell, top)  # the extent comes from the raster's window (below)

        base, peaks = 0.0, _BAD
        dem = _BAD
        t = tabs["terrain"]
        if t is not None and is_dem:
            peaks = ()
            dem = cls._check_dem(r, t, source)
        elif t is not None:
            n0 = r.count
            if "base_m" in t:
                base = r.number(t["base_m"], "terrain.base_m", lo=-MAX_ABS_HEIGHT_M, hi=MAX_ABS_HEIGHT_M)
            peaks = cls._check_peaks(r, t.get("peaks", []), world)
            if r.count != n0:
                peaks = _BAD

        geo = None
        g = tabs["geo"]
        if g is not None and not is_dem:
            lat = r.number(g["origin_lat_deg"], "geo.origin_lat_deg", lo=-89.0, hi=89.0, unit="deg") \
                if "origin_lat_deg" in g else _BAD
            lon = r.number(g["origin_lon_deg"], "geo.origin_lon_deg", lo=-180.0, hi=180.0, unit="deg") \
                if "origin_lon_deg" in g else _BAD
            if lat is not _BAD and lon is not _BAD:
                geo = GeoFrame.local(lat, lon)

        start = goal = clearance = _BAD
        lonlat: dict[str, tuple] = {}
        m = tabs["mission"]
        if m is not None:
            if "start_m" in m:
                start = r.vector(m["start_m"], "mission.start_m")
            if "goal_m" in m:
                goal = r.vector(m["goal_m"], "mission.goal_m")
            for k in ("start", "goal"):
                key = f"{k}_lonlat_alt"
                if key in m and f"{k}_m" not in m:
                    v = cls._check_lonlat_alt(r, m[key], f"mission.{key}")
                    if v is not _BAD:
                        lonlat[k] = v
                    if k == "start":
                        start = _BAD if v is _BAD else None
                    else:
                        goal = _BAD if v is _BAD else None
            if "clearance_m" in m:
                clearance = r.number(m["clearance_m"], "mission.clearance_m", nonneg=True, hi=MAX_CLEARANCE_M)

        vehicle = Vehicle()
        v = tabs["vehicle"]
        if v is not None:
            vals = {}
            for k, (lo, hi, unit) in VEHICLE_RANGES.items():
                if k in v:
                    vals[k] = r.number(v[k], f"vehicle.{k}", positive=True, lo=lo, hi=hi, unit=unit)
            for k, (lo, hi, unit) in ALTITUDE_LIMIT_RANGES.items():
                if k in v:
                    vals[k] = r.number(v[k], f"vehicle.{k}", positive=True, lo=lo, hi=hi, unit=unit)
            agl = vals.get("max_agl_m")
            if agl is not None and agl is not _BAD and clearance is not _BAD and agl < clearance:
                # on flat ground the distance to the surface is the height above it: no point
                # can be both clear of the terrain and under the ceiling
                r.add("vehicle.max_agl_m", f"the ceiling above ground ({agl:g} m) is below mission.clearance_m "
                                           f"({clearance:g} m): no point is both clear and under it")
                vals["max_agl_m"] = _BAD
            if all(k in vals for k in VEHICLE_RANGES) and all(x is not _BAD for x in vals.values()):
                vehicle = Vehicle(**vals)

        if world is _BAD or peaks is _BAD or base is _BAD or clearance is _BAD or (is_dem and dem is _BAD):
            raise r.error()
        raster = None
        if is_dem:
            # everything cheap is sound: now the raster (its metadata first, then the window's posts)
            if r.count:
                raise r.error()
            cell, top = world
            try:
                dw = read_dem(dem, cell, top, _max_nodes())
            except DemError as exc:
                for key, msg in exc.problems:
                    r.add(key, msg)
                raise r.error() from None
            size = (float(dw.size_xy[0]), float(dw.size_xy[1]), float(top))
            n0 = r.count
            for i, axis in enumerate("xyz"):
                if size[i] > MAX_WORLD_M:
                    r.add("terrain.dem", f"the window's extent along {axis} ({size[i]:g} m) exceeds 1000 km")
                elif cell[i] > size[i]:
                    r.add("world.cell_m", f"cell edge along {axis} ({cell[i]}) exceeds the world's extent there "
                                          f"({size[i]:g} m{', world.top_m' if i == 2 else ', the DEM window'})")
                elif cell[i] * MAX_CELLS_PER_AXIS < size[i]:
                    r.add("world.cell_m", f"cell edge along {axis} ({cell[i]}) is finer than the extent / "
                                          f"{MAX_CELLS_PER_AXIS} ({size[i] / MAX_CELLS_PER_AXIS:g}): more than "
                                          f"{MAX_CELLS_PER_AXIS} cells per axis")
            if r.count != n0:
                raise r.error()
            world = World(size_m=size, cell_m=tuple(cell))
            raster = dw.terrain
            geo = dw.geo
            below = int((raster.posts_z < 0.0).sum())
            if raster.sea_surface and below and vehicle.max_agl_m is not None:
                import warnings

                # the sea surface is the ground there: right over the sea, wrong over land below sea level
                warnings.warn(f"{source}: terrain.sea_surface = true: {below:,} of the window's "
                              f"{raster.posts_z.size:,} posts lie below 0 m (the lowest at "
                              f"{float(raster.posts_z.min()):.1f} m) and are planned as sea: the surface to clear and "
                              f"the ground the ceiling vehicle.max_agl_m is measured from is 0 m there. Over land "
                              f"below sea level (a depression, a polder) the ceiling is then that much higher above "
                              f"the real ground; terrain.sea_surface = false plans on it (docs/altitude.md)",
                              UserWarning, stacklevel=2)
        for k in ("start", "goal"):
            if k in lonlat:
                if geo is None:
                    r.add(f"mission.{k}_lonlat_alt", f"the world has no geographic frame: give mission.{k}_m, or "
                                                     f"place the world with [geo] origin_lat_deg and origin_lon_deg")
                    continue
                xyz = tuple(float(v) for v in geo.from_lonlat_alt(*lonlat[k]))
                if k == "start":
                    start = xyz
                else:
                    goal = xyz
        sc = cls(
            name=name if isinstance(name, str) and name else "scenario",
            description=desc if isinstance(desc, str) else "",
            world=world,
            base_m=base,
            peaks=peaks,
            start_m=start if start not in (_BAD, None) else (0.0, 0.0, 0.0),
            goal_m=goal if goal not in (_BAD, None) else (0.0, 0.0, 0.0),
            clearance_m=clearance,
            vehicle=vehicle,
            source=source,
            dem=dem if is_dem else None,
            geo=geo,
            _raster=raster,
        )
        for k, pt in (("start", start), ("goal", goal)):
            if pt is not _BAD and pt is not None:
                key = f"mission.{k}_lonlat_alt" if k in lonlat else f"mission.{k}_m"
                for msg in sc._point_problems(key, pt, lonlat.get(k)):
                    r.add(key, msg)
        if r.count:
            raise r.error()
        return sc

    @staticmethod
    def _misplaced_keys(r: _Checker, sec: str, val: Mapping, is_dem: bool) -> Mapping:
        """Keys of the other kind of world get a message of their own; returns the table without them."""
        wrong: dict[str, str] = {}
        if sec == "world" and is_dem and "size_m" in val:
            wrong["size_m"] = ("a DEM world's x/y extent is its window's: give world.top_m (the top of the flight "
                               "volume, m above mean sea level) and world.cell_m instead of size_m")
        if sec == "world" and not is_dem and "top_m" in val:
            wrong["top_m"] = "only for a DEM terrain (terrain.dem); a peak world's box is world.size_m"
        if sec == "terrain" and is_dem:
            for k in ("base_m", "peaks"):
                if k in val:
                    wrong[k] = "a DEM terrain has none: give terrain.dem or terrain.peaks, not both"
        if sec == "terrain" and not is_dem:
            for k in _DEM_KEYS:
                if k in val:
                    wrong[k] = "only with terrain.dem (a raster terrain)"
        for k, msg in wrong.items():
            r.add(f"{sec}.{k}", msg)
        return {k: v for k, v in val.items() if k not in wrong} if wrong else val

    @staticmethod
    def _check_lonlat_alt(r: _Checker, val: Any, key: str) -> Any:
        """(lon, lat, alt) checked, or ``_BAD``."""
        v = r.vector(val, key, unit="")
        if v is _BAD:
            return _BAD
        lon, lat, _alt = v
        ok = True
        if not -180.0 <= lon <= 180.0:
            r.add(f"{key}[0]", f"longitude must be within [-180, 180] degrees, got {lon}")
            ok = False
        if not -90.0 <= lat <= 90.0:
            r.add(f"{key}[1]", f"latitude must be within [-90, 90] degrees, got {lat}")
            ok = False
        return v if ok else _BAD

    @staticmethod
    def _check_dem(r: _Checker, t: Mapping, source: str) -> Any:
        """The ``[terrain]`` of a DEM world as a :class:`DemSpec` (path made absolute), or ``_BAD``."""
        n0 = r.count
        raw = t["dem"]
        path = _BAD
        if not isinstance(raw, str) or not raw.strip():
            r.add("terrain.dem", f"expected the path of a raster file (a string), got {_show(raw)}")
        elif "\x00" in raw or len(raw) > 4096:
            r.add("terrain.dem", f"not a usable path: {_show(raw)}")
        else:
            p = Path(raw).expanduser()
            if not p.is_absolute():
                p = _source_dir(source) / p
            path = os.path.abspath(p)
        kw: dict = {}
        for key in ("bounds", "bounds_lonlat"):
            if key in t:
                v = t[key]
                if not isinstance(v, (list, tuple)) or len(v) != 4:
                    r.add(f"terrain.{key}", f"expected [west, south, east, north] (4 numbers), got {_show(v)}")
                    continue
                nums = tuple(r.number(x, f"terrain.{key}[{i}]", unit="") for i, x in enumerate(v))
                if any(x is _BAD for x in nums):
                    continue
                if not (nums[0] < nums[2] and nums[1] < nums[3]):
                    r.add(f"terrain.{key}", f"expected [west, south, east, north] with west < east and south < "
                                            f"north, got {list(nums)}")
                    continue
                if key == "bounds_lonlat" and not (-180.0 <= nums[0] and nums[2] <= 180.0 and -90.0 <= nums[1]
                                                   and nums[3] <= 90.0):
                    r.add("terrain.bounds_lonlat", f"longitudes must be within [-180, 180] and latitudes within "
                                                   f"[-90, 90] degrees, got {list(nums)}")
                    continue
                kw[key] = nums
        if "bounds" in t and "bounds_lonlat" in t:
            r.add("terrain.bounds_lonlat", "give terrain.bounds or terrain.bounds_lonlat, not both")
        if "band" in t:
            b = t["band"]
            if isinstance(b, bool) or not isinstance(b, (int, np.integer)) or not 1 <= int(b) <= MAX_BAND:
                r.add("terrain.band", f"expected a band number (an integer from 1), got {_show(b)}")
            else:
                kw["band"] = int(b)
        if "resample_m" in t:
            lo, hi = RESAMPLE_RANGE_M
            v = r.number(t["resample_m"], "terrain.resample_m", positive=True, lo=lo, hi=hi)
            if v is not _BAD:
                kw["resample_m"] = v
        if "crs" in t:
            c = t["crs"]
            if not isinstance(c, str) or not c.strip() or len(c) > 20_000:
                r.add("terrain.crs", f"expected a CRS as text (e.g. \"EPSG:32616\"), got {_show(c)}")
            else:
                why = metric_crs_problem(c)
                if why:
                    r.add("terrain.crs", why)
                else:
                    kw["crs"] = c
        for key in ("fill_nodata", "sea_surface"):
            if key in t:
                if not isinstance(t[key], (bool, np.bool_)):
                    r.add(f"terrain.{key}", f"expected true or false, got {_show(t[key])}")
                else:
                    kw[key] = bool(t[key])
        if r.count != n0 or path is _BAD:
            return _BAD
        return DemSpec(path=path, **kw)

    @staticmethod
    def _check_peaks(r: _Checker, raw: Any, world: Any) -> Any:
        """The peaks as a tuple of :class:`Peak`, or ``_BAD`` (problems recorded)."""
        if not isinstance(raw, (list, tuple)):
            r.add("terrain.peaks", f"expected an array of tables, got {type(raw).__name__} {_show(raw)}")
            return _BAD
        if len(raw) > MAX_PEAKS:
            r.add("terrain.peaks", f"{len(raw)} peaks, more than the limit of {MAX_PEAKS}")
            return _BAD
        lo_w, hi_w = PEAK_WIDTH_RANGE_M
        ranges = {
            "x_m": dict(lo=-MAX_ABS_PEAK_XY_M, hi=MAX_ABS_PEAK_XY_M),
            "y_m": dict(lo=-MAX_ABS_PEAK_XY_M, hi=MAX_ABS_PEAK_XY_M),
            "h_m": dict(lo=-MAX_ABS_HEIGHT_M, hi=MAX_ABS_HEIGHT_M),
            # a peak narrower than a metre is no terrain a grid can hold (and
            # its exp() overflows the analytic derivatives)
            "sx_m": dict(positive=True, lo=lo_w, hi=hi_w),
            "sy_m": dict(positive=True, lo=lo_w, hi=hi_w),
        }
        peaks = []
        ok = True
        for i, pk in enumerate(raw):
            where = f"terrain.peaks[{i}]"
            if not isinstance(pk, Mapping):
                r.add(where, f"expected a table, got {_show(pk)}")
                ok = False
                continue
            n0 = r.count
            r.check_keys(pk, _PEAK_KEYS, (), where)
            vals = {k: r.number(pk[k], f"{where}.{k}", **ranges[k]) for k in _PEAK_KEYS if k in pk}
            if r.count != n0:
                ok = False
                continue
            p = Peak(**vals)
            if world is not _BAD:
                msg = _peak_effect_problem(p, world.size_m)
                if msg:
                    r.add(where, msg)
                    ok = False
                    continue
            peaks.append(p)
        return tuple(peaks) if ok else _BAD

    def _point_problems(self, key: str, pt, lonlat=None) -> list[str]:
        """Why start or goal ``pt`` is unusable: outside the world, under or too near the terrain.
        ``lonlat``: the (lon, lat, alt) it was given as, for the message."""
        size = np.asarray(self.world.size_m)
        p = np.asarray(pt, dtype=float)
        outside = [f"{axis} = {p[i]} is outside the world [0, {size[i]}]"
                   for i, axis in enumerate("xyz") if not 0.0 <= p[i] <= size[i]]
        if outside:
            msg = "; ".join(outside)
            if self.dem is not None:
                where = f"{list(lonlat)} (lon, lat, alt) is at {[round(float(v), 3) for v in p]} m: " \
                    if lonlat is not None else ""
                low = ": a DEM world's flight volume starts at sea level" if p[2] < 0 else ""
                msg = (f"{where}outside the DEM window: {msg} (x and y from the window's south-west corner, "
                       f"z from 0 m above mean sea level up to world.top_m{low})")
            elif lonlat is not None:
                msg = f"{list(lonlat)} (lon, lat, alt) is at {[round(float(v), 3) for v in p]} m: {msg}"
            return [msg]
        gap = float(p[2] - self.terrain.height_light(p[0], p[1]))  # (numpy: loading compiles nothing)
        # the point as it was given: lon/lat/alt with its place in the frame, or x/y/z
        where = (f"{list(lonlat)} (lon, lat, alt; at {[round(float(v), 3) for v in p]} m in the world)"
                 if lonlat is not None else f"{list(pt)}")
        if gap < 0:
            return [f"{where} is {-gap:.1f} m under the terrain surface (terrain height {p[2] - gap:.1f} m there)"]
        if self._surely_clear(p, gap):
            clr = math.inf
        else:
            clr = float(self.terrain.clearance(p, cap_m=max(2 * self.clearance_m, 1.0))[0])
        if clr < self.clearance_m:
            return [f"{where} is {_metres(clr)} m from the terrain, closer than mission.clearance_m = "
                    f"{self.clearance_m} by {_metres(self.clearance_m - clr)} m"]
        ceiling = self.vehicle.max_agl_m
        if ceiling is not None and gap > ceiling:
            return [f"{where} is {_metres(gap)} m above the ground, over the ceiling vehicle.max_agl_m = "
                    f"{ceiling:g} m by {_metres(gap - ceiling)} m (terrain height {p[2] - gap:.1f} m there)"]
        return []

    def _surely_clear(self, p, gap: float) -> bool:
        """Is the point certainly clear of the terrain by a rigorous height bound alone (no exact
        clearance, so loading a scenario compiles no clearance kernel)? A surface point within
        ``clearance_m`` horizontally is no higher than the height bound over the square of that
        half-width, one farther away is farther than ``clearance_m``."""
        c = float(self.clearance_m)
        if c <= 0.0:
            return gap >= 0.0
        _, hi = self.terrain.height_range(p[0] - c, p[0] + c, p[1] - c, p[1] + c)
        return math.isfinite(hi) and float(p[2]) - hi >= c

    def validate(self) -> None:
        """Check start and goal: inside the world and clear of the terrain.

        Raises one :class:`ScenarioError` listing every problem found.
        """
        ceiling = self.vehicle.max_agl_m
        if ceiling is not None and not (isinstance(ceiling, (int, float)) and math.isfinite(ceiling)
                                        and ceiling >= self.clearance_m):
            raise ScenarioError(f"{self.source}: vehicle.max_agl_m: the ceiling above ground ({ceiling!r} m) must be "
                                f"a number not below mission.clearance_m ({self.clearance_m:g} m)")
        problems = [f"{self.source}: {key}: {msg}"
                    for key, pt in (("mission.start_m", self.start_m), ("mission.goal_m", self.goal_m))
                    for msg in self._point_problems(key, pt)]
        if problems:
            raise ScenarioError(*problems)

    def to_dict(self) -> dict:
        """The scenario as a table with the file's keys (``from_dict`` inverts it).

        A DEM world gives its raster's absolute path, its ``[world]`` as ``cell_m`` and
        ``top_m``, and no ``[geo]`` (the raster gives it); start and goal are in metres."""
        d = {
            "name": self.name,
            "description": self.description,
            "world": {"size_m": list(self.world.size_m), "cell_m": list(self.world.cell_m)},
            "terrain": {"base_m": self.base_m, "peaks": [dataclasses.asdict(p) for p in self.peaks]},
            "mission": {"start_m": list(self.start_m), "goal_m": list(self.goal_m), "clearance_m": self.clearance_m},
            "vehicle": self.vehicle.to_dict(),
        }
        if self.dem is not None:
            d["world"] = {"cell_m": list(self.world.cell_m), "top_m": self.world.size_m[2]}
            d["terrain"] = self.dem.to_dict()
        elif self.geo is not None and self.geo.origin_lat_deg is not None:
            d["geo"] = {"origin_lat_deg": self.geo.origin_lat_deg, "origin_lon_deg": self.geo.origin_lon_deg}
        return d

    def replace(self, **changes) -> "Scenario":
        """A copy with top-level fields changed, validated like a file.

        A DEM world's copy keeps its loaded raster unless the world, the DEM or the frame
        change (then the raster is loaded again, from the loader's cache when unchanged)."""
        fields = {f.name for f in dataclasses.fields(self) if not f.name.startswith("_")}
        unknown = sorted(set(changes) - fields)
        if unknown:
            raise TypeError(f"Scenario.replace: no field {', '.join(map(repr, unknown))} "
                            f"(fields: {', '.join(sorted(fields))})")
        # the structured fields take their own types (a table goes through from_dict)
        for key, kind in (("world", World), ("vehicle", Vehicle), ("geo", GeoFrame), ("dem", DemSpec)):
            if key in changes and not (changes[key] is None and key in ("geo", "dem")) \
                    and not isinstance(changes[key], kind):
                raise TypeError(f"Scenario.replace: {key} must be an instance of {kind.__module__}.{kind.__name__} "
                                f"(or change the scenario's table: Scenario.from_dict), got "
                                f"{type(changes[key]).__name__}")
        if "peaks" in changes:
            pk = changes["peaks"]
            if not isinstance(pk, (tuple, list)) or not all(isinstance(p, Peak) for p in pk):
                held = "" if not isinstance(pk, (tuple, list)) else \
                    " holding " + ", ".join(sorted({type(p).__name__ for p in pk}))
                raise TypeError(f"Scenario.replace: peaks must be a sequence of acoplan.scenario.Peak, got "
                                f"{type(pk).__name__}{held}")
            changes = {**changes, "peaks": tuple(pk)}
        sc = dataclasses.replace(self, **changes)
        if self.terrain_model is not None:
            sc.validate()
            return sc
        keeps_raster = not ({"world", "dem", "geo", "_raster"} & set(changes))
        if self.dem is not None and self._raster is not None and keeps_raster:
            sc.validate()
            return sc
        return Scenario.from_dict(sc.to_dict(), source=self.source)

    def with_terrain(self, terrain: TerrainModel) -> "Scenario":
        """The same world box, cells, mission and vehicle over another terrain (any
        :class:`acoplan.terrain.TerrainModel`); start and goal are validated against it."""
        if not isinstance(terrain, TerrainModel):
            raise TypeError(f"terrain must be an acoplan.terrain.TerrainModel, got {type(terrain).__name__}")
        sc = dataclasses.replace(self, base_m=0.0, peaks=(), terrain_model=terrain, dem=None, _raster=None)
        sc.validate()
        return sc

    # -- derived --------------------------------------------------------------------
    @cached_property
    def terrain(self) -> TerrainModel:
        if self.terrain_model is not None:
            return self.terrain_model
        if self._raster is not None:
            return self._raster
        if self.dem is not None:
            return read_dem(self.dem, self.world.cell_m, self.world.size_m[2], _max_nodes()).terrain
        return Terrain(self.base_m, self.peaks_array)

    @property
    def is_dem(self) -> bool:
        """Is the terrain a raster from a file (``[terrain] dem = ...``)?"""
        return self.dem is not None and self.terrain_model is None

    @property
    def peaks_array(self) -> np.ndarray:
        """Peaks as an (P, 5) array of x_m, y_m, h_m, sx_m, sy_m."""
        if not self.peaks:
            return np.zeros((0, 5))
        return np.array([[p.x_m, p.y_m, p.h_m, p.sx_m, p.sy_m] for p in self.peaks], dtype=float)

    @property
    def start(self) -> np.ndarray:
        return np.array(self.start_m, dtype=float)

    @property
    def goal(self) -> np.ndarray:
        return np.array(self.goal_m, dtype=float)

    @property
    def size(self) -> np.ndarray:
        return np.array(self.world.size_m, dtype=float)

    @property
    def cell(self) -> np.ndarray:
        return np.array(self.world.cell_m, dtype=float)

    def with_cell(self, cell_m: float | tuple[float, float, float]) -> "Scenario":
        """The same scenario on another grid resolution."""
        if self.terrain_model is not None:
            many = isinstance(cell_m, (list, tuple, np.ndarray))
            c = tuple(float(v) for v in cell_m) if many else (float(cell_m),) * 3
            return dataclasses.replace(self, world=World(size_m=self.world.size_m, cell_m=c))
        d = self.to_dict()
        d["world"]["cell_m"] = list(cell_m) if isinstance(cell_m, (list, tuple, np.ndarray)) else cell_m
        return Scenario.from_dict(d, source=self.source)


def _max_nodes() -> int:
    """The grid size a world builds by default (a DEM window larger than that is refused at load)."""
    try:
        from .world import DEFAULT_MAX_NODES
    except ImportError:  # pragma: no cover - acoplan.world always defines it
        return 20_000_000
    return int(DEFAULT_MAX_NODES)


def _source_dir(source: str) -> Path:
    """The directory a scenario's relative paths are relative to: its file's, else the current one."""
    try:
        p = Path(source)
        if p.is_file():
            return p.resolve().parent
    except (OSError, ValueError):
        pass
    return Path.cwd()


def _peak_effect_problem(p: Peak, size_m) -> str:
    """Why peak ``p`` has no effect over the world's x/y footprint ("" if it has one)."""
    sx, sy = size_m[0], size_m[1]
    dx = max(0.0, -p.x_m, p.x_m - sx)
    dy = max(0.0, -p.y_m, p.y_m - sy)
    effect = abs(p.h_m) * math.exp(-((dx / p.sx_m) ** 2) - (dy / p.sy_m) ** 2)
    if effect >= MIN_PEAK_EFFECT_M:
        return ""
    if p.h_m == 0.0:
        return "h_m = 0: the peak has no effect on the terrain; remove it"
    where = (f"the peak at ({_fmt(p.x_m)}, {_fmt(p.y_m)}) m is {math.hypot(dx, dy):.6g} m from the world's "
             f"x/y footprint [0, {_fmt(sx)}] x [0, {_fmt(sy)}] and" if dx or dy else
             f"the peak at ({_fmt(p.x_m)}, {_fmt(p.y_m)}) m")
    if effect > 0.0:
        shown = f"{effect:.2g} m"
    else:  # exp() underflowed: give the order of magnitude
        log10 = math.log10(abs(p.h_m)) - ((dx / p.sx_m) ** 2 + (dy / p.sy_m) ** 2) / math.log(10.0)
        shown = f"about 1e{math.floor(log10)} m"
    return (f"{where} adds at most {shown} to the terrain over the world (less than "
            f"{MIN_PEAK_EFFECT_M:g} m): it has no effect; remove it or check its position, height and units")
