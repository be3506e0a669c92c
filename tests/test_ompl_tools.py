"""The field's own tools read the benchmark's results.

* Planner Arena's loader (``plannerarena.database.load_database``) opens
  ``results.db`` and sees the experiment, every planner (the OMPL reference
  rows at both budgets among them), the run metrics and the progress traces
  (the ACO's per-iteration history, OMPL's anytime best cost).
* OMPL's ``ompl_benchmark_statistics.py`` (shipped in the ompl wheel) turns the
  OMPL benchmark log ``ompl_logs/small.log`` into a database whose runs and
  progress are those of ``results.db``; Planner Arena reads that one too.

One quick benchmark on the tiny world (tests/data/small.toml): 2 seeds, OMPL
budgets 0.1 s and 0.2 s.
"""

from __future__ import annotations

import json
import math
import sqlite3
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

pytest.importorskip("ompl")

REPO = Path(__file__).resolve().parents[1]
SMALL = str(Path(__file__).parent / "data" / "small.toml")
OMPL_LABELS = ("ompl-rrtstar@0.1s", "ompl-rrtstar@0.2s", "ompl-bitstar@0.1s", "ompl-bitstar@0.2s")


def _load_database():
    """plannerarena.database.load_database; importing it imports shiny, whose telemetry module raises a
    DeprecationWarning (opentelemetry._logs) that is not ours: silenced for the import only."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        database = pytest.importorskip("plannerarena.database")
    return database.load_database


def _read(load, db):
    # the loader itself must run clean: any warning it raises on our schema fails the test
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return load(db)


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("ompl_tools") / "out"
    r = subprocess.run([sys.executable, "-m", "benchmarks.run", SMALL, "--quick", "--seeds", "2",
                        "--ompl-budgets", "0.1", "0.2s", "--out", str(out), "--no-plots", "--jobs", "2"],
                       cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    runs = json.loads((out / "results.json").read_text())["runs"]
    return out, runs, r


def test_the_benchmark_ran_the_ompl_references(bench):
    out, runs, r = bench
    labels = {x["label"] for x in runs}
    for lab in OMPL_LABELS:
        assert {lab, f"spline({lab})", f"refined({lab})", f"refined(spline({lab}))"} <= labels, lab
        raw = [x for x in runs if x["label"] == lab]
        assert len(raw) == 2 and sorted(x["seed_index"] for x in raw) == [0, 1]
    # OMPL run i has ACO run i's seed (paired), and its budget is the label's
    aco = {x["seed_index"]: x["seed"] for x in runs if x["label"] == "aco-proposed"}
    for x in runs:
        if x["stage"] == "raw" and x["planner"].startswith("ompl-"):
            assert x["seed"] == aco[x["seed_index"]]
            assert x["info"]["time_budget_s"] == float(x["planner"].split("@")[1].rstrip("s"))
            assert x["status"] == "success" and x["collision_free"], x["message"]
    assert "OMPL REFERENCE ROWS" in r.stdout and "NOT deterministic" in r.stdout
    summary = (out / "summary.md").read_text()
    assert "OMPL RRT* — reference, 0.1 s budget (`ompl-rrtstar@0.1s`)" in summary
    assert "not deterministic" in summary
    seeding = summary.split("### 2. Seeding comparison")[1].split("### 3.")[0]
    for lab in OMPL_LABELS:  # the OMPL paths and their splines seed the Drake refinement
        assert f"| `{lab}` (ref.) | 1 |" in seeding and f"| `spline({lab})` (ref.) | 1 |" in seeding


def test_planner_arena_loads_results_db(bench):
    out, runs, _ = bench
    load = _load_database()
    d = _read(load, out / "results.db")
    assert d["problem_names"] == ["small"]
    assert d["parameters"] == []  # no experiment columns beyond OMPL's twelve
    exp = d["experiments"]
    assert exp.height == 1 and exp["experiment"].to_list() == ["small"]
    assert str(exp["version"][0]).startswith("acoplan ")
    for a in ("time", "solved", "solution length", "solution smoothness", "solution clearance",
              "correct solution", "status", "iterations", "time budget"):
        assert a in d["attributes"], a

    df = d["runs"]
    assert df.height == len(runs)
    planners = {str(p) for p in df["planner"].unique().to_list()}
    assert planners == {x["label"] for x in runs}
    assert set(OMPL_LABELS) <= planners and {"aco-proposed", "astar", "refined(straight)"} <= planners
    assert set(df["experiment"].unique().to_list()) == {"small"}

    # every run's metrics as the loader sees them, against the benchmark's own records
    by_key = {x["key"]: x for x in runs}
    seen = 0
    for row in df.iter_rows(named=True):
        rec = by_key[row["run key"]]
        assert str(row["planner"]) == rec["label"]
        assert row["solved"] == int(bool(rec["path_m"]))
        assert row["time"] == (None if rec["time_s"] is None else pytest.approx(rec["time_s"]))
        if rec["length_m"] is None:
            assert row["solution length"] is None
        else:
            assert row["solution length"] == pytest.approx(rec["length_m"], rel=1e-12)
        if rec["label"] in OMPL_LABELS:
            assert row["time budget"] == rec["info"]["time_budget_s"] and row["iteration budget"] is None
            assert row["status"] == 6 and row["correct solution"] == 1
            seen += 1
    assert seen == 2 * len(OMPL_LABELS)
    # the status ENUM resolves through the enums table, as Planner Arena's bar chart does
    enums = d["enums"].filter(d["enums"]["name"] == "status")
    assert enums.height == 10
    assert set(df["status"].unique().to_list()) <= set(enums["value"].to_list())
    assert "Exact solution" in enums.filter(enums["value"] == 6)["description"].to_list()

    # progress: the ACO's history (20 iterations in --quick) and OMPL's anytime trace, joined as the app does
    prog = d["progress"].join(df.select("id", "planner", "run key"), left_on="runid", right_on="id")
    assert {"time", "best cost", "iteration"} <= set(prog.columns)
    for rec in runs:
        if rec["stage"] != "raw" or not rec["history"]:
            continue
        mine = prog.filter(prog["run key"] == rec["key"]).sort("time")
        assert mine.height == len(rec["history"]), rec["label"]
        times = mine["time"].to_list()
        assert all(b > a for a, b in zip(times, times[1:]))
        best = mine["best cost"].to_list()
        if rec["planner"].startswith("aco-"):
            assert mine.height == 20
            assert best == pytest.approx([h["best_so_far_m"] for h in rec["history"]])
            assert mine["iteration"].to_list() == list(range(1, 21))
        else:  # OMPL: real times since the solve started, strictly improving costs
            assert best == pytest.approx([h["best_cost_m"] for h in rec["history"]])
            assert times == pytest.approx([h["time_s"] for h in rec["history"]])
            assert all(b < a for a, b in zip(best, best[1:]))
            assert all(math.isfinite(c) for c in best)
    planners_with_progress = {str(p) for p in prog["planner"].unique().to_list()}
    assert set(OMPL_LABELS) <= planners_with_progress and "aco-proposed" in planners_with_progress


def test_ompl_log_through_ompl_benchmark_statistics(bench, tmp_path):
    import ompl

    out, runs, _ = bench
    script = Path(ompl.__file__).parent / "ompl_benchmark_statistics.py"
    if not script.is_file():
        pytest.skip(f"{script} is not in this ompl install")
    log = out / "ompl_logs" / "small.log"
    assert log.is_file()
    db = tmp_path / "from_log.db"
    r = subprocess.run([sys.executable, str(script), "-d", str(db), str(log)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Parsing data for ompl-rrtstar@0.1s" in r.stdout

    con, ref = sqlite3.connect(db), sqlite3.connect(out / "results.db")
    try:
        assert con.execute("SELECT name, version, runcount FROM experiments").fetchall() == [
            ("small", ref.execute("SELECT version FROM experiments").fetchone()[0], 2)]
        names = {n for (n,) in con.execute("SELECT name FROM plannerConfigs")}
        assert names == {x["label"] for x in runs}
        cols = {c[1] for c in con.execute("PRAGMA table_info(runs)")}
        assert {"time", "solved", "solution_length", "status", "correct_solution", "seed_index", "run_key"} <= cols
        per = dict(con.execute("""SELECT p.name, count(*) FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid
                                  GROUP BY p.name"""))
        for lab in OMPL_LABELS:
            assert per[lab] == 2
        assert sum(per.values()) == len(runs)
        # runs and progress as OMPL's parser stored them equal results.db's, value for value
        q = """SELECT p.name, r.* FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid ORDER BY r.run_key"""
        assert [x[:1] + x[4:] for x in con.execute(q)] == [x[:1] + x[4:] for x in ref.execute(q)]
        qp = """SELECT r.run_key, g.* FROM progress g JOIN runs r ON r.id = g.runid ORDER BY r.run_key, g.time"""
        a, b = [x[:1] + x[2:] for x in con.execute(qp)], [x[:1] + x[2:] for x in ref.execute(qp)]
        assert a == b and len(a) == sum(len(x["history"]) for x in runs)
        # the script's views: the best configuration per planner name
        assert con.execute("SELECT count(*) FROM bestPlannerConfigs").fetchone()[0] == len(names)
    finally:
        con.close()
        ref.close()
    # and Planner Arena reads the database made by OMPL's script
    d = _read(_load_database(), db)
    assert set(OMPL_LABELS) <= {str(p) for p in d["runs"]["planner"].unique().to_list()}
    assert d["runs"].height == len(runs)
