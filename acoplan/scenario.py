"""Scenario files: world box, peak-model terrain, mission and vehicle.

A scenario is a TOML file (the keys are a public interface)::

    name = "simple"
    description = "..."
    [world]
    size_m = [10000.0, 10000.0, 2000.0]
    cell_m = 100.0                # or [dx, dy, dz]
    [terrain]
    base_m = 0.0
    peaks = [ { x_m = 2500.0, y_m = 3000.0, h_m = 1200.0, sx_m = 800.0, sy_m = 900.0 } ]
    [mission]
    start_m = [300.0, 300.0, 200.0]
    goal_m = [9700.0, 9700.0, 250.0]
    clearance_m = 50.0
    [vehicle]
    v_max_mps = 20.0
    a_max_mps2 = 4.0
    min_turn_radius_m = 200.0

Every problem with a file is a :class:`ScenarioError` that names the file and
the key. Unknown keys are errors too: a misspelt key must not be dropped.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .paths import scenarios_dir
from .terrain import Terrain

__all__ = ["Scenario", "ScenarioError", "Peak", "World", "Vehicle"]


class ScenarioError(ValueError):
    """A scenario file (or dict) is malformed; the message names file and key."""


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
    v_max_mps: float = 20.0
    a_max_mps2: float = 4.0
    min_turn_radius_m: float = 200.0


_TOP_KEYS = {"name", "description", "world", "terrain", "mission", "vehicle"}
_SECTION_KEYS = {
    "world": ({"size_m", "cell_m"}, set()),
    "terrain": ({"peaks"}, {"base_m"}),
    "mission": ({"start_m", "goal_m", "clearance_m"}, set()),
    "vehicle": ({"v_max_mps", "a_max_mps2", "min_turn_radius_m"}, set()),
}
_PEAK_KEYS = ("x_m", "y_m", "h_m", "sx_m", "sy_m")


class _Reader:
    """Typed access to a parsed TOML table with errors naming source and key."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, msg: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {key}: {msg}")

    def table(self, data: Mapping, key: str) -> Mapping:
        if key not in data:
            raise self.fail(key, "missing section")
        val = data[key]
        if not isinstance(val, Mapping):
            raise self.fail(key, f"expected a table, got {type(val).__name__}")
        return val

    def number(self, data: Mapping, key: str, name: str, *, positive=False, nonneg=False) -> float:
        if key not in data:
            raise self.fail(name, "missing key")
        return self.as_number(data[key], name, positive=positive, nonneg=nonneg)

    def as_number(self, val: Any, name: str, *, positive=False, nonneg=False) -> float:
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise self.fail(name, f"expected a number, got {val!r}")
        val = float(val)
        if not math.isfinite(val):
            raise self.fail(name, f"must be finite, got {val}")
        if positive and val <= 0:
            raise self.fail(name, f"must be positive, got {val}")
        if nonneg and val < 0:
            raise self.fail(name, f"must be non-negative, got {val}")
        return val

    def vector(self, data: Mapping, key: str, name: str, *, positive=False) -> tuple[float, float, float]:
        if key not in data:
            raise self.fail(name, "missing key")
        val = data[key]
        if not isinstance(val, (list, tuple)) or len(val) != 3:
            raise self.fail(name, f"expected a list of 3 numbers, got {val!r}")
        return tuple(self.as_number(v, f"{name}[{i}]", positive=positive) for i, v in enumerate(val))  # type: ignore[return-value]

    def check_keys(self, data: Mapping, allowed: set[str], where: str) -> None:
        unknown = sorted(set(data) - allowed)
        if unknown:
            prefix = f"{where}." if where else ""
            raise self.fail(
                prefix + unknown[0],
                f"unknown key (allowed here: {', '.join(sorted(allowed))})",
            )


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

    # -- construction -------------------------------------------------------------
    @classmethod
    def load(cls, name_or_path: str | Path) -> "Scenario":
        """Load a bare name from ``data/scenarios/`` or a path to a TOML file."""
        text = str(name_or_path)
        path = Path(text)
        bundled = scenarios_dir() / (text if text.endswith(".toml") else f"{text}.toml")
        if not path.exists() and "/" not in text and "\\" not in text:
            path = bundled
            if not path.exists():
                known = ", ".join(sorted(p.stem for p in scenarios_dir().glob("*.toml")))
                raise ScenarioError(f"{text}: no such scenario (known names: {known}; or give a path to a .toml file)")
        if not path.is_file():
            raise ScenarioError(f"{path}: no such file")
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
        except UnicodeDecodeError as exc:
            raise ScenarioError(f"{path}: not valid TOML: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
        except OSError as exc:
            raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: Mapping, source: str = "<dict>") -> "Scenario":
        """Validate a parsed scenario table (same keys as the TOML file)."""
        r = _Reader(source)
        if not isinstance(data, Mapping):
            raise ScenarioError(f"{source}: expected a table at top level")
        r.check_keys(data, _TOP_KEYS, "")
        for sec, (required, optional) in _SECTION_KEYS.items():
            if sec == "vehicle" and sec not in data:
                continue
            tab = r.table(data, sec)
            r.check_keys(tab, required | optional, sec)
        name = data.get("name", Path(source).stem)
        if not isinstance(name, str) or not name:
            raise r.fail("name", f"expected a non-empty string, got {name!r}")
        desc = data.get("description", "")
        if not isinstance(desc, str):
            raise r.fail("description", f"expected a string, got {desc!r}")

        w = data["world"]
        size = r.vector(w, "size_m", "world.size_m", positive=True)
        if "cell_m" not in w:
            raise r.fail("world.cell_m", "missing key")
        cell_raw = w["cell_m"]
        if isinstance(cell_raw, (list, tuple)):
            cell = r.vector(w, "cell_m", "world.cell_m", positive=True)
        else:
            c = r.as_number(cell_raw, "world.cell_m", positive=True)
            cell = (c, c, c)
        for i, axis in enumerate("xyz"):
            if cell[i] > size[i]:
                raise r.fail("world.cell_m", f"cell edge along {axis} ({cell[i]}) exceeds world.size_m[{i}] ({size[i]})")

        t = data["terrain"]
        base = r.number(t, "base_m", "terrain.base_m") if "base_m" in t else 0.0
        raw_peaks = t["peaks"]
        if not isinstance(raw_peaks, list):
            raise r.fail("terrain.peaks", f"expected an array of tables, got {type(raw_peaks).__name__}")
        peaks = []
        for i, pk in enumerate(raw_peaks):
            where = f"terrain.peaks[{i}]"
            if not isinstance(pk, Mapping):
                raise r.fail(where, f"expected a table, got {pk!r}")
            r.check_keys(pk, set(_PEAK_KEYS), where)
            vals = {}
            for k in _PEAK_KEYS:
                vals[k] = r.number(pk, k, f"{where}.{k}", positive=k in ("sx_m", "sy_m"))
            for k in ("sx_m", "sy_m"):
                # a peak narrower than a metre is no terrain a grid can hold (and
                # its exp() overflows the analytic derivatives)
                if vals[k] < 1.0:
                    raise r.fail(f"{where}.{k}", f"must be at least 1 m, got {vals[k]}")
            peaks.append(Peak(**vals))

        m = data["mission"]
        start = r.vector(m, "start_m", "mission.start_m")
        goal = r.vector(m, "goal_m", "mission.goal_m")
        clearance = r.number(m, "clearance_m", "mission.clearance_m", nonneg=True)

        if "vehicle" in data:
            v = data["vehicle"]
            vehicle = Vehicle(
                v_max_mps=r.number(v, "v_max_mps", "vehicle.v_max_mps", positive=True),
                a_max_mps2=r.number(v, "a_max_mps2", "vehicle.a_max_mps2", positive=True),
                min_turn_radius_m=r.number(v, "min_turn_radius_m", "vehicle.min_turn_radius_m", positive=True),
            )
        else:
            vehicle = Vehicle()

        sc = cls(
            name=name,
            description=desc,
            world=World(size_m=size, cell_m=cell),
            base_m=base,
            peaks=tuple(peaks),
            start_m=start,
            goal_m=goal,
            clearance_m=clearance,
            vehicle=vehicle,
            source=source,
        )
        sc.validate()
        return sc

    def validate(self) -> None:
        """Check start and goal: inside the world and clear of the terrain."""
        size = np.asarray(self.world.size_m)
        for key, pt in (("mission.start_m", self.start_m), ("mission.goal_m", self.goal_m)):
            p = np.asarray(pt)
            for i, axis in enumerate("xyz"):
                if not 0.0 <= p[i] <= size[i]:
                    raise ScenarioError(
                        f"{self.source}: {key}: {axis} = {p[i]} is outside the world [0, {size[i]}]"
                    )
            gap = float(self.terrain.vertical_gap(p)[0])
            if gap < 0:
                raise ScenarioError(
                    f"{self.source}: {key}: {list(pt)} is {-gap:.1f} m under the terrain surface "
                    f"(terrain height {p[2] - gap:.1f} m there)"
                )
            clr = float(self.terrain.clearance(p, cap_m=max(2 * self.clearance_m, 1.0))[0])
            if clr < self.clearance_m:
                raise ScenarioError(
                    f"{self.source}: {key}: {list(pt)} is {clr:.1f} m from the terrain, "
                    f"closer than mission.clearance_m = {self.clearance_m} by {self.clearance_m - clr:.1f} m"
                )

    def to_dict(self) -> dict:
        """The scenario as a table with the file's keys (``from_dict`` inverts it)."""
        return {
            "name": self.name,
            "description": self.description,
            "world": {"size_m": list(self.world.size_m), "cell_m": list(self.world.cell_m)},
            "terrain": {"base_m": self.base_m, "peaks": [dataclasses.asdict(p) for p in self.peaks]},
            "mission": {"start_m": list(self.start_m), "goal_m": list(self.goal_m), "clearance_m": self.clearance_m},
            "vehicle": dataclasses.asdict(self.vehicle),
        }

    def replace(self, **changes) -> "Scenario":
        """A copy with top-level fields changed, validated like a file."""
        sc = dataclasses.replace(self, **changes)
        return Scenario.from_dict(sc.to_dict(), source=self.source)

    # -- derived --------------------------------------------------------------------
    @cached_property
    def terrain(self) -> Terrain:
        return Terrain(self.base_m, self.peaks_array)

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
        d = self.to_dict()
        d["world"]["cell_m"] = float(cell_m) if np.isscalar(cell_m) else list(cell_m)  # type: ignore[arg-type]
        return Scenario.from_dict(d, source=self.source)
