"""The benchmark harness: CLI errors, outputs, OMPL database, resume, --jobs determinism."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks import run as bench_run
from benchmarks.common import derive_seed, independent_check, stable_hash
from benchmarks.store import RunStore

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"
SMALL = str(DATA / "small.toml")
BROKEN = sorted((DATA / "broken").glob("*.toml"))


def cli(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "benchmarks.run", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def load_runs(out: Path) -> list[dict]:
    return json.loads((out / "results.json").read_text())["runs"]


def meta(out: Path) -> dict:
    return json.loads((out / "results.json").read_text())["meta"]


# ------------------------------------------------------------------------- CLI errors

def test_broken_scenario_exits_2_one_line(tmp_path):
    r = cli(BROKEN[0], "--out", tmp_path / "o", "--no-plots")
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert BROKEN[0].name in lines[0]


@pytest.mark.parametrize("path", BROKEN, ids=[p.stem for p in BROKEN])
def test_every_broken_scenario_is_a_usage_error(path, tmp_path, capsys):
    code = bench_run.main([str(path), "--out", str(tmp_path / "o"), "--no-plots"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err


def test_unknown_planner_exits_2(tmp_path):
    r = cli(SMALL, "--planners", "astar", "rrt-star", "--out", tmp_path / "o")
    assert r.returncode == 2
    assert "rrt-star" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("argv", [["--seeds", "0"], ["--jobs", "0"], ["--seeds", "x"], ["--stages", "bogus"],
                                  ["--bogus-option"], []])
def test_bad_arguments_exit_2(argv, tmp_path, capsys):
    args = ([SMALL] if argv else []) + argv + ["--out", str(tmp_path / "o")]
    assert bench_run.main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err


def test_unknown_scenario_name_exits_2(tmp_path, capsys):
    assert bench_run.main(["no-such-scenario", "--out", str(tmp_path / "o")]) == 2
    assert "no such scenario" in capsys.readouterr().err


def test_help_explains_every_option():
    r = cli("--help")
    assert r.returncode == 0
    for opt in ("--seeds", "--planners", "--out", "--jobs", "--quick", "--no-plots", "--stages",
                "--refine-seeds", "--base-seed"):
        assert opt in r.stdout


# ------------------------------------------------------------------------- helpers

def test_seed_derivation_is_keyed_not_ordered():
    a = [derive_seed(0, "ab12cd34ef", i) for i in range(5)]
    assert a == [derive_seed(0, "ab12cd34ef", i) for i in range(5)]
    assert len(set(a)) == 5
    assert derive_seed(0, "ab12cd34ef", 3) != derive_seed(1, "ab12cd34ef", 3)
    assert derive_seed(0, "ab12cd34ef", 3) != derive_seed(0, "ffffffff00", 3)


def test_stable_hash_canonical():
    assert stable_hash({"a": 1, "b": [1.0, 2]}) == stable_hash({"b": [1.0, 2], "a": 1})
    assert stable_hash({"a": 1}) != stable_hash({"a": 2})


def test_independent_check_catches_a_path_through_the_terrain():
    from acoplan import Scenario

    sc = Scenario.load(SMALL)
    through = np.vstack([sc.start, sc.goal])  # the straight segment cuts the peaks
    chk = independent_check(sc, through)
    assert chk["collision_free"] is False
    high = np.array([sc.start, [sc.start[0], sc.start[1], 390.0], [sc.goal[0], sc.goal[1], 390.0], sc.goal])
    assert independent_check(sc, high)["collision_free"] is True


def test_store_cuts_a_torn_line_and_keeps_the_rest(tmp_path):
    with RunStore(tmp_path) as st:
        st.append({"key": "a", "status": "success"})
        st.append({"key": "b", "status": "error"})
    with open(tmp_path / "runs.jsonl", "ab") as fh:
        fh.write(b'{"key": "c", "sta')  # killed mid-write
    with RunStore(tmp_path) as st:
        assert st.done("a") and not st.done("b") and not st.done("c")
        assert st.skipped_lines == 1
        st.append({"key": "c", "status": "success"})
    with RunStore(tmp_path) as st:
        assert st.done("c") and st.skipped_lines == 0


def test_store_is_locked_against_a_second_process(tmp_path):
    from benchmarks.store import StoreLocked

    with RunStore(tmp_path):
        with pytest.raises(StoreLocked):
            RunStore(tmp_path)


# ------------------------------------------------------------------------- astar-only run (fast)

def test_astar_only_run_resume_and_held_out_copy(tmp_path, capsys):
    # a held-out scenario given by path: a copy of small with a different goal
    text = (DATA / "small.toml").read_text().replace('name = "small"', 'name = "held-out"').replace(
        "goal_m = [950.0, 950.0, 80.0]", "goal_m = [950.0, 900.0, 100.0]")
    held = tmp_path / "held_out.toml"
    held.write_text(text)
    out = tmp_path / "o"
    args = [str(held), "--planners", "astar", "astar-layered", "--stages", "raw", "spline", "--out", str(out),
            "--no-plots", "--jobs", "1"]
    assert bench_run.main(args) == 0
    runs = load_runs(out)
    assert {r["label"] for r in runs} == {"astar", "astar-layered", "spline(astar)", "spline(astar-layered)"}
    assert all(r["scenario"] == "held-out" for r in runs)
    assert meta(out)["executed_runs"] == 4
    n_lines = len((out / "runs.jsonl").read_text().splitlines())
    capsys.readouterr()
    assert bench_run.main(args) == 0
    assert meta(out)["executed_runs"] == 0 and meta(out)["reused_runs"] == 4
    assert len((out / "runs.jsonl").read_text().splitlines()) == n_lines
    assert "0 executed, 4 reused" in capsys.readouterr().out
    # changing the file invalidates its runs (the key holds the content hash)
    held.write_text(text.replace("clearance_m = 20.0", "clearance_m = 25.0"))
    assert bench_run.main(args) == 0
    assert meta(out)["executed_runs"] == 4


# ------------------------------------------------------------------------- the full quick run

@pytest.fixture(scope="module")
def quick_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("bench")
    out1, out2 = base / "jobs1", base / "jobs2"
    common = [SMALL, "--quick", "--seeds", "2"]
    r1 = cli(*common, "--out", out1, "--jobs", "1")
    assert r1.returncode == 0, r1.stderr[-3000:]
    r2 = cli(*common, "--out", out2, "--jobs", "2", "--no-plots")
    assert r2.returncode == 0, r2.stderr[-3000:]
    return out1, out2, r1


def test_quick_run_writes_everything(quick_runs):
    out, _, r = quick_runs
    for f in ("summary.md", "results.json", "results.db", "runs.jsonl"):
        assert (out / f).is_file(), f
    assert "QUICK MODE" in r.stdout
    summary = (out / "summary.md").read_text()
    for text in ("Optimal path length", "Obstacle avoidance success", "Proposed Method (smoothed)",
                 "Seeding comparison", "Paper ratio", "Ordering of path length", "QUICK MODE"):
        assert text in summary, text
    pngs = {p.name for p in out.glob("*.png")}
    assert {"small_convergence.png", "small_paths.png", "small_profiles.png"} <= pngs
    runs = load_runs(out)
    labels = {r["label"] for r in runs}
    for p in ("aco-traditional", "aco-heuristic", "aco-heuristic-evaporation", "aco-proposed", "astar",
              "astar-layered"):
        assert p in labels and f"spline({p})" in labels and f"refined({p})" in labels
        assert f"refined(spline({p}))" in labels
    assert "refined(straight)" in labels
    aco = [r for r in runs if r["label"] == "aco-proposed"]
    assert len(aco) == 2 and len({r["seed"] for r in aco}) == 2
    assert len([r for r in runs if r["label"] == "astar"]) == 1  # deterministic: once
    assert all(r["status"] != "error" for r in runs), [r["message"] for r in runs if r["status"] == "error"]
    for r in runs:
        assert isinstance(r["collision_free"], bool)
        if r["path_m"]:
            assert np.asarray(r["path_m"]).shape[1] == 3
    assert all(len(r["history"]) == 20 for r in aco)  # quick: n_iterations 20
    refined = [r for r in runs if r["stage"] == "refined" and r["path_m"]]
    assert refined and all(len(r["times_s"]) == len(r["path_m"]) for r in refined)


def test_ompl_database(quick_runs):
    out, _, _ = quick_runs
    con = sqlite3.connect(out / "results.db")
    try:
        tables = {t for (t,) in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        assert {"experiments", "plannerConfigs", "runs", "progress", "enums"} <= tables
        exp_cols = {c[1] for c in con.execute("PRAGMA table_info(experiments)")}
        assert {"id", "name", "totaltime", "timelimit", "memorylimit", "runcount", "version", "hostname",
                "cpuinfo", "date", "seed", "setup"} <= exp_cols
        run_cols = {c[1]: c[2] for c in con.execute("PRAGMA table_info(runs)")}
        for c, t in (("time", "REAL"), ("solved", "BOOLEAN"), ("solution_length", "REAL"),
                     ("solution_smoothness", "REAL"), ("solution_clearance", "REAL"), ("status", "ENUM")):
            assert run_cols.get(c) == t, c
        assert con.execute("SELECT name FROM experiments").fetchall() == [("small",)]
        n_runs = con.execute("SELECT count(*) FROM runs").fetchone()[0]
        assert n_runs == len(load_runs(out))
        names = {n for (n,) in con.execute("SELECT name FROM plannerConfigs")}
        assert {"aco-proposed", "spline(aco-proposed)", "refined(spline(aco-proposed))", "astar"} <= names
        # the ACO history is in progress: 20 iterations x 2 seeds x 4 variants
        n_prog = con.execute("""SELECT count(*) FROM progress JOIN runs ON progress.runid = runs.id
                                JOIN plannerConfigs p ON runs.plannerid = p.id
                                WHERE p.name LIKE 'aco-%'""").fetchone()[0]
        assert n_prog == 20 * 2 * 4
        assert con.execute("SELECT count(*) FROM enums WHERE name = 'status'").fetchone()[0] >= 9
        best = con.execute("""SELECT best_cost FROM progress JOIN runs ON progress.runid = runs.id
                              WHERE runs.solved = 1 ORDER BY progress.runid, progress.time""").fetchall()
        assert best
    finally:
        con.close()


def test_jobs_1_and_2_give_the_same_numbers(quick_runs):
    out1, out2, _ = quick_runs

    def index(out):
        return {(r["label"], r["seed_index"]): r for r in load_runs(out)}

    a, b = index(out1), index(out2)
    assert a.keys() == b.keys()
    for k in a:
        assert a[k]["key"] == b[k]["key"]
        assert a[k]["length_m"] == b[k]["length_m"], k
        assert a[k]["iterations"] == b[k]["iterations"], k
        assert a[k]["path_m"] == b[k]["path_m"], k
        assert a[k]["collision_free"] == b[k]["collision_free"], k


def test_resume_does_no_new_runs(quick_runs):
    out, _, _ = quick_runs
    n_lines = len((out / "runs.jsonl").read_text().splitlines())
    r = cli(SMALL, "--quick", "--seeds", "2", "--out", out, "--jobs", "1", "--no-plots")
    assert r.returncode == 0, r.stderr[-2000:]
    m = meta(out)
    assert m["executed_runs"] == 0 and m["reused_runs"] == m["runs_total"] > 0
    assert len((out / "runs.jsonl").read_text().splitlines()) == n_lines
