"""The benchmark's runs as OMPL benchmark log files (``out/ompl_logs/<scenario>.log``).

One log per scenario (an OMPL "experiment"), in the text format that
``ompl::tools::Benchmark::saveResultsToStream`` writes and that OMPL's parser
``readBenchmarkLog`` (``ompl/_benchmark_statistics.py`` in the ompl wheel,
driven by ``ompl_benchmark_statistics.py``) reads::

    ompl_benchmark_statistics.py -d benchmark.db out/ompl_logs/simple.log

The format, as that parser reads it (line by line; ``readLogValue`` takes one
whitespace-separated token and checks the fixed ones):

* ``acoplan version 0.1.0``: library name (first token) and version (last);
  the database's ``version`` becomes ``acoplan 0.1.0``, as in results.db;
* ``Experiment <name>``: the last token only, so the scenario's name with
  whitespace replaced by ``_``;
* ``0 experiment properties`` (parameters of the experiment: none);
* ``Running on <hostname>``, ``Starting at <date>``;
* the setup and the CPU info as multi-line values between ``<<<|`` and
  ``|>>>`` lines (the setup: the command line and the scenario file);
* ``<seed> is the random seed``, ``<t> seconds per run`` (0: the runs have no
  common limit; the OMPL budgets are in the planners' names and settings),
  ``0 MB per run``, ``<n> runs per planner`` (the --seeds of the ACO),
  ``<t> seconds spent to collect the data``;
* ``1 enum type`` and ``status|Unknown status|...|Infeasible``;
* ``<k> planners``, then per planner (one per label of results.db:
  ``aco-proposed``, ``spline(aco-proposed)``, ``ompl-rrtstar@1s``,
  ``refined(spline(ompl-rrtstar@1s))``, ...):

  - its name line;
  - ``<c> common properties`` and ``name TYPE = value`` lines (its configuration,
    flattened; the database keeps them joined as ``plannerConfigs.settings``);
  - ``<p> properties for each run`` and ``name TYPE`` lines: the run columns of
    results.db (:data:`benchmarks.store.RUN_COLUMNS`) with spaces for
    underscores (the parser joins the words with ``_`` again);
  - ``<r> runs`` and one line per run: every value followed by ``"; "``; an
    empty value (or ``nan``, ``inf``) is NULL;
  - for planners with a history (ACO, OMPL): ``<q> progress properties for each
    run``, ``time REAL`` and the other :data:`benchmarks.store.PROGRESS_COLUMNS`,
    ``<r> runs`` and one line per run of ``v,v,...,;`` samples (an empty line
    for a run without one);
  - a ``.`` line.

Values are written with ``repr`` (floats round-trip exactly); strings lose
``;``, ``,`` and line breaks, which the format cannot carry.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from .store import OMPL_STATUS, PROGRESS_COLUMNS, RUN_COLUMNS, progress_rows, run_values, write_text_atomic

__all__ = ["log_text", "write_ompl_logs"]


def _token(s: str) -> str:
    return re.sub(r"\s+", "_", str(s).strip()) or "unnamed"


def _clean(s: str) -> str:
    return re.sub(r"[;,\r\n]+", " ", str(s)).strip()


def _value(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    return _clean(v)


def _multiline(text: str) -> list[str]:
    lines = [ln for ln in str(text).splitlines() if not ln.startswith("|>>>")]
    return ["<<<|", *lines, "|>>>"]


def _sql_type(v) -> str:
    if isinstance(v, bool):
        return "BOOLEAN"
    if isinstance(v, int):
        return "INTEGER"
    if isinstance(v, float):
        return "REAL"
    return "VARCHAR(128)"


def _flatten(obj, prefix="") -> list[tuple[str, object]]:
    if isinstance(obj, dict):
        out = []
        for k in sorted(obj, key=str):
            out += _flatten(obj[k], f"{prefix}{_token(k)}.")
        return out
    if isinstance(obj, (list, tuple)):
        return [(prefix[:-1], json.dumps(obj))]
    return [(prefix[:-1] or "value", obj)]


def _settings(config) -> list[str]:
    lines = []
    for name, v in _flatten(config or {}):
        lines.append(f"{name} {_sql_type(v)} = {_value(v) if v is not None else 'None'}")
    return lines


def log_text(experiment: dict, runs: list[dict]) -> str:
    """One experiment (``experiment``: the dict report.py builds for results.db) as an OMPL log."""
    version = experiment.get("version") or "acoplan"
    lib, _, ver = version.partition(" ")
    out = [f"{lib} version {ver or '0.0.0'}", f"Experiment {_token(experiment['name'])}",
           "0 experiment properties",
           f"Running on {_token(experiment.get('hostname') or 'unknown')}",
           f"Starting at {experiment.get('date') or ''}"]
    out += _multiline(experiment.get("setup") or "")
    out += _multiline(experiment.get("cpuinfo") or "")
    out += [f"{int(experiment.get('seed') or 0)} is the random seed",
            f"{float(experiment.get('timelimit') or 0.0)!r} seconds per run",
            f"{float(experiment.get('memorylimit') or 0.0)!r} MB per run",
            f"{int(experiment.get('runcount') or 0)} runs per planner",
            f"{float(experiment.get('totaltime') or 0.0)!r} seconds spent to collect the data",
            "1 enum type", "|".join(("status",) + OMPL_STATUS)]
    planners: dict[str, list[dict]] = {}
    for r in runs:
        planners.setdefault(r["label"], []).append(r)
    out.append(f"{len(planners)} planners")
    for name, rs in planners.items():
        out.append(_clean(name))
        settings = _settings(rs[0].get("config"))
        out.append(f"{len(settings)} common properties")
        out += settings
        out.append(f"{len(RUN_COLUMNS)} properties for each run")
        out += [f"{c.replace('_', ' ')} {t}" for c, t, _ in RUN_COLUMNS]
        out.append(f"{len(rs)} runs")
        out += ["".join(f"{_value(v)}; " for v in run_values(r)) for r in rs]
        prog = [progress_rows(r) for r in rs]
        if any(prog):
            out.append(f"{len(PROGRESS_COLUMNS) + 1} progress properties for each run")
            out += ["time REAL"] + [f"{c.replace('_', ' ')} {t}" for c, t, _ in PROGRESS_COLUMNS]
            out.append(f"{len(rs)} runs")
            out += ["".join("".join(f"{_value(v)}," for v in row) + ";" for row in rows) for rows in prog]
        out.append(".")
    return "\n".join(out) + "\n"


def write_ompl_logs(directory: str | Path, experiments: list[dict], runs: list[dict]) -> list[Path]:
    """Write one ``<scenario>.log`` per experiment into ``directory`` (atomically each); their paths."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    files, seen = [], {}
    for e in experiments:
        base = re.sub(r"[^A-Za-z0-9_.-]+", "_", e["name"]) or "scenario"
        seen[base] = seen.get(base, -1) + 1
        name = base if seen[base] == 0 else f"{base}-{seen[base]}"
        f = d / f"{name}.log"
        write_text_atomic(f, log_text(e, [r for r in runs if r["scenario_hash"] == e["scenario_hash"]]))
        files.append(f)
    return files
