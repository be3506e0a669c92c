"""The results store of one ``--out`` directory.

``runs.jsonl``
    The durable log: one JSON object per finished run, appended, flushed and
    fsynced as soon as the run ends, so an interrupted benchmark loses only
    the runs still in flight. A torn last line (a kill mid-write) is cut off
    when the log is reopened. Every run has a ``key`` (a hash of the scenario
    file's content, planner, stage, seed and the configuration, chained
    through the stages a run derives from); a rerun reuses every key already
    logged, except runs that ended in an exception (status ``"error"``),
    which are retried.
``results.json``
    The runs of the current request plus metadata, rebuilt from the log at the
    end and written atomically (temporary file + ``os.replace``).
``results.db``
    The same runs as an SQLite database in the schema of OMPL's
    ``ompl_benchmark_statistics.py`` (tables ``experiments``,
    ``plannerConfigs``, ``runs``, ``progress``, ``enums``), so Planner Arena
    and OMPL's plotting script can open it. One experiment per scenario, one
    planner configuration per stage label (``aco-proposed``,
    ``spline(aco-proposed)``, ``refined(spline(aco-proposed))``, ...). Run
    properties follow OMPL's names with spaces as underscores (``time``,
    ``solved``, ``solution_length``, ``solution_smoothness``,
    ``solution_clearance``, ``correct_solution``, ``status`` ENUM, ...); the
    ACO's per-iteration history is in ``progress`` (``best_cost`` etc.; OMPL
    keys progress by time, so ``time`` is the run's wall time scaled to
    the iteration, ``iteration`` the iteration itself). The OMPL reference
    planners (labels ``ompl-rrtstar@1s``, ...) put their anytime best-cost
    trace there too, at its real times (seconds since the solve started) and
    with OMPL's iteration counter; their runs carry ``time_budget`` /
    ``iteration_budget``.

    The schema is checked against the readers of the field: Planner Arena's
    ``plannerarena.database.load_database`` (tests/test_ompl_tools.py) and the
    tables OMPL's ``ompl_benchmark_statistics.py`` creates (whose
    ``experiments.seed`` is ``VARCHAR(24)``, as here). Planner Arena takes the
    run attributes from the fourth column of ``runs`` on and the experiment
    parameters from the thirteenth column of ``experiments`` on, so the column
    order of those tables matters.
``ompl_logs/<scenario>.log``
    The same runs in OMPL's benchmark *log* format (benchmarks/ompl_log.py).
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import sqlite3
import tempfile
from pathlib import Path
from typing import Iterable

__all__ = ["RunStore", "StoreLocked", "write_json_atomic", "write_text_atomic", "write_ompl_db", "OMPL_STATUS",
           "RUN_COLUMNS", "PROGRESS_COLUMNS", "run_values", "progress_rows"]


class StoreLocked(RuntimeError):
    """Another benchmark process holds the --out directory."""


class RunStore:
    """Append-only run log with resume by key."""

    def __init__(self, out_dir: str | Path):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.path = self.dir / "runs.jsonl"
        self.records: dict[str, dict] = {}
        self.skipped_lines = 0
        self._fh = open(self.path, "a+b")
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._fh.close()
            raise StoreLocked(f"{self.dir}: another benchmark run is using this --out directory") from None
        self._load()

    def _load(self) -> None:
        fh = self._fh
        fh.seek(0)
        data = fh.read()
        if data and not data.endswith(b"\n"):
            # a torn last line from an interrupted write: drop it
            cut = data.rfind(b"\n") + 1
            fh.truncate(cut)
            fh.flush()
            os.fsync(fh.fileno())
            data = data[:cut]
            self.skipped_lines += 1
        for line in data.splitlines():
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                self.skipped_lines += 1
                continue
            if isinstance(rec, dict) and "key" in rec:
                self.records[rec["key"]] = rec

    def done(self, key: str) -> bool:
        rec = self.records.get(key)
        return rec is not None and rec.get("status") != "error"

    def get(self, key: str) -> dict | None:
        return self.records.get(key)

    def append(self, rec: dict) -> None:
        line = json.dumps(rec, separators=(",", ":"), allow_nan=False) + "\n"
        self._fh.seek(0, os.SEEK_END)
        self._fh.write(line.encode())
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.records[rec["key"]] = rec

    def close(self) -> None:
        if not self._fh.closed:
            try:
                fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
            finally:
                self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _atomic_target(path: Path):
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.fchmod(fd, 0o644)  # mkstemp makes 0600; results are for reading
    return fd, Path(tmp)


def write_json_atomic(path: str | Path, obj) -> None:
    write_text_atomic(path, json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n")


def write_text_atomic(path: str | Path, text: str) -> None:
    path = Path(path)
    fd, tmp = _atomic_target(path)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


# -- OMPL benchmark database ------------------------------------------------------

#: OMPL's ompl::base::PlannerStatus, in enum order (the ``enums`` rows of "status")
OMPL_STATUS = ("Unknown status", "Invalid start", "Invalid goal", "Unrecognized goal type", "Timeout",
               "Approximate solution", "Exact solution", "Crash", "Abort", "Infeasible")
_UNKNOWN, _APPROX, _EXACT, _CRASH, _INFEASIBLE = 0, 5, 6, 7, 9

_SCHEMA = """
CREATE TABLE experiments
    (id INTEGER PRIMARY KEY AUTOINCREMENT, name VARCHAR(512),
    totaltime REAL, timelimit REAL, memorylimit REAL, runcount INTEGER,
    version VARCHAR(128), hostname VARCHAR(1024), cpuinfo TEXT,
    date DATETIME, seed VARCHAR(24), setup TEXT);
CREATE TABLE plannerConfigs
    (id INTEGER PRIMARY KEY AUTOINCREMENT,
    name VARCHAR(512) NOT NULL, settings TEXT);
CREATE TABLE enums
    (name VARCHAR(512), value INTEGER, description TEXT,
    PRIMARY KEY (name, value));
CREATE TABLE runs
    (id INTEGER PRIMARY KEY AUTOINCREMENT, experimentid INTEGER, plannerid INTEGER,
    {run_columns},
    FOREIGN KEY (experimentid) REFERENCES experiments(id) ON DELETE CASCADE,
    FOREIGN KEY (plannerid) REFERENCES plannerConfigs(id) ON DELETE CASCADE);
CREATE TABLE progress
    (runid INTEGER, time REAL, {progress_columns}, PRIMARY KEY (runid, time),
    FOREIGN KEY (runid) REFERENCES runs(id) ON DELETE CASCADE);
"""


def _ompl_status(rec: dict) -> int:
    st = rec.get("status")
    if st == "error":
        return _CRASH
    if rec.get("stage") == "refined":
        if not rec.get("path_m"):
            return _CRASH if st not in ("infeasible", "no-input") else _INFEASIBLE
        return _EXACT if rec.get("feasible") else _APPROX
    if st == "success":
        return _EXACT
    if st == "infeasible":
        return _INFEASIBLE
    return _UNKNOWN


def _b(x):
    return None if x is None else int(bool(x))


# (column, SQL type, value of a record)
RUN_COLUMNS = (
    ("time", "REAL", lambda r: r.get("time_s")),
    ("memory", "REAL", lambda r: None),
    ("solved", "BOOLEAN", lambda r: int(bool(r.get("path_m")))),
    ("approximate_solution", "BOOLEAN",
     lambda r: None if not r.get("path_m") else int(r.get("stage") == "refined" and not r.get("feasible"))),
    ("correct_solution", "BOOLEAN", lambda r: _b(r.get("collision_free")) if r.get("path_m") else None),
    ("solution_length", "REAL", lambda r: r.get("length_m")),
    ("solution_smoothness", "REAL", lambda r: r.get("smoothness")),
    ("solution_clearance", "REAL", lambda r: r.get("min_clearance_m")),
    ("solution_segments", "INTEGER", lambda r: max(len(r["path_m"]) - 1, 0) if r.get("path_m") else None),
    ("status", "ENUM", _ompl_status),
    ("graph_time", "REAL", lambda r: r.get("graph_time_s")),
    ("iterations", "INTEGER", lambda r: r.get("iterations")),
    ("seed", "INTEGER", lambda r: r.get("seed")),
    ("seed_index", "INTEGER", lambda r: r.get("seed_index")),
    ("stage", "VARCHAR(16)", lambda r: r.get("stage")),
    ("turning_points", "INTEGER", lambda r: r.get("turning_points")),
    ("max_curvature", "REAL", lambda r: r.get("max_curvature_per_m")),
    ("max_speed", "REAL", lambda r: r.get("max_speed_mps")),
    ("max_acceleration", "REAL", lambda r: r.get("max_accel_mps2")),
    ("feasible", "BOOLEAN", lambda r: _b(r.get("feasible"))),
    ("min_vertical_gap", "REAL", lambda r: r.get("min_vertical_gap_m")),
    ("time_budget", "REAL", lambda r: (r.get("info") or {}).get("time_budget_s") if r.get("stage") == "raw" else None),
    ("iteration_budget", "INTEGER",
     lambda r: (r.get("info") or {}).get("max_iterations") if r.get("stage") == "raw" else None),
    ("acoplan_status", "VARCHAR(32)", lambda r: r.get("status")),
    ("run_key", "VARCHAR(32)", lambda r: r.get("key")),
)

# (column, SQL type, history keys: the first present is used; the ACO's, then OMPL's)
PROGRESS_COLUMNS = (
    ("best_cost", "REAL", ("best_so_far_m", "best_cost_m")),
    ("iteration_best_cost", "REAL", ("iteration_best_m",)),
    ("mean_cost", "REAL", ("mean_m",)),
    ("iteration", "INTEGER", ("iteration",)),
    ("finished_ants", "INTEGER", ("finished",)),
    ("dead_ends", "INTEGER", ("dead_ends",)),
)


def _num(x):
    if isinstance(x, bool):
        return int(x)
    if isinstance(x, (int, float)) or x is None:
        return x
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def run_values(rec: dict) -> list:
    """The values of :data:`RUN_COLUMNS` for one record (numbers, or strings for VARCHAR columns)."""
    return [f(rec) if t.startswith("VARCHAR") else _num(f(rec)) for _, t, f in RUN_COLUMNS]


def progress_rows(rec: dict) -> list[list]:
    """``[time, *PROGRESS_COLUMNS]`` per history entry of a record, with distinct increasing times.

    OMPL's history has times (seconds since the solve started); the ACO's has none, so the run's
    time is spread over its iterations. The iteration is the entry's own, else its position (1-based).
    """
    hist = rec.get("history") or []
    total = rec.get("time_s") or 0.0
    n = len(hist)
    rows, last = [], -1.0
    for i, h in enumerate(hist):
        t = h.get("time_s")
        if t is None:
            t = total * (i + 1) / n if total > 0 else float(i + 1)
        t = float(t)
        if t <= last:  # progress is keyed by (run, time): keep the samples distinct
            t = math.nextafter(last, math.inf)
        last = t
        row = [t]
        for c, _, keys in PROGRESS_COLUMNS:
            v = next((h[k] for k in keys if h.get(k) is not None), None)
            if v is None and c == "iteration" and not any(k in h for k in keys):
                v = i + 1
            row.append(_num(v))
        rows.append(row)
    return rows


def write_ompl_db(path: str | Path, experiments: Iterable[dict], runs: list[dict]) -> None:
    """Write ``runs`` as an OMPL benchmark database (replacing ``path`` atomically).

    ``experiments``: dicts with name, scenario_hash, totaltime, runcount,
    version, hostname, cpuinfo, date, seed, setup. A run belongs to the
    experiment with its ``scenario_hash``.
    """
    path = Path(path)
    fd, tmp = _atomic_target(path)
    os.close(fd)
    try:
        con = sqlite3.connect(tmp)
        try:
            cur = con.cursor()
            cur.execute("PRAGMA foreign_keys = ON")
            cur.executescript(_SCHEMA.format(
                run_columns=", ".join(f'"{c}" {t}' for c, t, _ in RUN_COLUMNS),
                progress_columns=", ".join(f'"{c}" {t}' for c, t, _ in PROGRESS_COLUMNS)))
            cur.executemany("INSERT INTO enums VALUES (?, ?, ?)",
                            [("status", i, d) for i, d in enumerate(OMPL_STATUS)])
            exp_ids = {}
            for e in experiments:
                cur.execute("INSERT INTO experiments (name, totaltime, timelimit, memorylimit, runcount, version,"
                            " hostname, cpuinfo, date, seed, setup) VALUES (?,?,?,?,?,?,?,?,?,?,?)",
                            (e["name"], e.get("totaltime", 0.0), e.get("timelimit", 0.0), e.get("memorylimit", 0.0),
                             e.get("runcount", 0), e.get("version", "acoplan"), e.get("hostname", ""),
                             e.get("cpuinfo", ""), e.get("date", ""), str(e.get("seed", 0)), e.get("setup", "")))
                exp_ids[e["scenario_hash"]] = cur.lastrowid
            planner_ids: dict[tuple, int] = {}
            cols = ", ".join(["experimentid", "plannerid"] + [f'"{c}"' for c, _, _ in RUN_COLUMNS])
            qs = ", ".join("?" * (len(RUN_COLUMNS) + 2))
            pcols = ", ".join(["runid", "time"] + [f'"{c}"' for c, _, _ in PROGRESS_COLUMNS])
            pqs = ", ".join("?" * (len(PROGRESS_COLUMNS) + 2))
            for r in runs:
                name = r["label"]
                settings = json.dumps(r.get("config", {}), sort_keys=True)
                pk = (name, settings)
                if pk not in planner_ids:
                    cur.execute("INSERT INTO plannerConfigs (name, settings) VALUES (?, ?)", (name, settings))
                    planner_ids[pk] = cur.lastrowid
                values = [exp_ids[r["scenario_hash"]], planner_ids[pk]] + run_values(r)
                cur.execute(f"INSERT INTO runs ({cols}) VALUES ({qs})", values)
                runid = cur.lastrowid
                rows = [[runid] + row for row in progress_rows(r)]
                if rows:
                    cur.executemany(f"INSERT INTO progress ({pcols}) VALUES ({pqs})", rows)
            con.commit()
        finally:
            con.close()
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
