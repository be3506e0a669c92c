"""The benchmark harness: CLI errors, outputs, OMPL database, resume, --jobs determinism, OMPL references."""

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
#: the OMPL references of the quick fixture: a wall-clock budget (not reproducible) and an iteration cap
QUICK_OMPL = ["--ompl-budgets", "0.1s", "300it"]
OMPL_WALL = ("ompl-rrtstar@0.1s", "ompl-bitstar@0.1s")
OMPL_ITER = ("ompl-rrtstar@300it", "ompl-bitstar@300it")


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
    from acoplan import Scenario, ScenarioError

    code = bench_run.main([str(path), "--out", str(tmp_path / "o"), "--no-plots"])
    err = capsys.readouterr().err
    assert code == 2
    assert "Traceback" not in err and err.endswith("\n")
    lines = err.splitlines()
    # the first problem on the error line, every further problem of the file on a line of its own,
    # indented by two spaces
    assert lines[0].startswith("python -m benchmarks.run: error: ") and lines[0].strip() != "error:"
    with pytest.raises(ScenarioError) as exc:
        Scenario.load(path)
    further = list(exc.value.problems[1:]) + (["(and"] if exc.value.omitted else [])
    assert len(lines) == 1 + len(further), err
    for line, problem in zip(lines[1:], further):
        assert line.startswith("  ") and not line.startswith("   "), err
        assert line[2:].startswith(problem.splitlines()[0]), err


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
                "--refine-seeds", "--base-seed", "--ompl-budgets", "--ompl-seeds"):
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
    common = [SMALL, "--quick", "--seeds", "2", *QUICK_OMPL]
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
                 "Seeding comparison", "as hypotheses on", "Ordering of path length", "QUICK MODE"):
        assert text in summary, text
    pngs = {p.name for p in out.glob("*.png")}
    assert {"small_convergence.png", "small_paths.png", "small_profiles.png"} <= pngs
    runs = load_runs(out)
    labels = {r["label"] for r in runs}
    for p in ("aco-traditional", "aco-heuristic", "aco-heuristic-evaporation", "aco-proposed", "astar",
              "astar-layered") + OMPL_WALL + OMPL_ITER:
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
    # the OMPL references: 2 seeds (min(--seeds, 3)) per budget, seeds paired with the ACO's,
    # refined from 1 seed (--quick), marked as references with their budget in the summary
    for p in OMPL_WALL + OMPL_ITER:
        raw = [r for r in runs if r["label"] == p]
        assert [r["seed"] for r in raw] == [r["seed"] for r in aco], p
        assert all(r["path_m"] and r["collision_free"] for r in raw), [r["message"] for r in raw]
        assert len([r for r in runs if r["label"] == f"refined({p})"]) == 1
    assert all(r["info"]["terminated_by"] == "iterations" and r["info"]["max_iterations"] == 300
               for r in runs if r["label"] in OMPL_ITER)
    assert "OMPL RRT* — reference, 0.1 s budget (`ompl-rrtstar@0.1s`) | 2 (ref.)" in summary
    assert "OMPL BIT* — reference, 300 iterations budget (`ompl-bitstar@300it`)" in summary
    assert "OMPL REFERENCE ROWS" in summary and "not deterministic" in summary
    assert (out / "ompl_logs" / "small.log").is_file()
    m = meta(out)
    assert m["ompl"]["seeds"] == 2 and m["ompl"]["budgets"] == ["0.1s", "300it"] and m["ompl"]["wall_clock"]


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
        # the ACO history is in progress: 20 iterations x 2 seeds x 5 colonies (the four variants and aco-best)
        n_prog = con.execute("""SELECT count(*) FROM progress JOIN runs ON progress.runid = runs.id
                                JOIN plannerConfigs p ON runs.plannerid = p.id
                                WHERE p.name LIKE 'aco-%'""").fetchone()[0]
        assert n_prog == 20 * 2 * 5
        assert con.execute("SELECT count(*) FROM enums WHERE name = 'status'").fetchone()[0] >= 9
        best = con.execute("""SELECT best_cost FROM progress JOIN runs ON progress.runid = runs.id
                              WHERE runs.solved = 1 ORDER BY progress.runid, progress.time""").fetchall()
        assert best
    finally:
        con.close()


def test_jobs_1_and_2_give_the_same_numbers(quick_runs):
    """Every number is the same with --jobs 1 and 2, except those of OMPL under a wall-clock budget (and
    their splines and refinements): how far OMPL gets in 0.1 s depends on the machine's load. Their keys
    (what the run is) are the same; OMPL under an iteration cap is reproducible and compared too."""
    from benchmarks.common import inner_planner

    out1, out2, _ = quick_runs

    def index(out):
        return {(r["label"], r["seed_index"]): r for r in load_runs(out)}

    a, b = index(out1), index(out2)
    assert a.keys() == b.keys()
    compared = set()
    for k in a:
        assert a[k]["key"] == b[k]["key"]
        if inner_planner(k[0]) in OMPL_WALL:
            continue
        compared.add(inner_planner(k[0]))
        assert a[k]["length_m"] == b[k]["length_m"], k
        assert a[k]["iterations"] == b[k]["iterations"], k
        assert a[k]["path_m"] == b[k]["path_m"], k
        assert a[k]["collision_free"] == b[k]["collision_free"], k
    assert set(OMPL_ITER) <= compared and "aco-proposed" in compared and "straight" in compared


def test_resume_does_no_new_runs(quick_runs):
    out, _, _ = quick_runs
    n_lines = len((out / "runs.jsonl").read_text().splitlines())
    r = cli(SMALL, "--quick", "--seeds", "2", *QUICK_OMPL, "--out", out, "--jobs", "1", "--no-plots")
    assert r.returncode == 0, r.stderr[-2000:]
    m = meta(out)
    assert m["executed_runs"] == 0 and m["reused_runs"] == m["runs_total"] > 0
    assert len((out / "runs.jsonl").read_text().splitlines()) == n_lines


# ------------------------------------------------------------------------- OMPL reference rows: options

def test_default_planners_include_ompl_at_two_budgets_on_three_seeds():
    args = bench_run.parse_args([SMALL])
    ompl = [p for p in args.planners if p.startswith("ompl-")]
    assert ompl == ["ompl-rrtstar@1s", "ompl-rrtstar@5s", "ompl-bitstar@1s", "ompl-bitstar@5s"]
    assert args.planners[:7] == ["aco-traditional", "aco-heuristic", "aco-heuristic-evaporation", "aco-proposed",
                                 "aco-best", "astar", "astar-layered"]
    assert args.seeds == 10 and args.ompl_seeds == 3
    q = bench_run.parse_args([SMALL, "--quick"])
    assert [p for p in q.planners if p.startswith("ompl-rrtstar")] == ["ompl-rrtstar@0.2s", "ompl-rrtstar@0.5s"]
    assert q.ompl_seeds == 2  # min(--seeds 2, 3)
    assert bench_run.parse_args([SMALL, "--seeds", "2", "--ompl-seeds", "5"]).ompl_seeds == 2  # capped
    assert bench_run.parse_args([SMALL, "--ompl-seeds", "10"]).ompl_seeds == 10
    one = bench_run.parse_args([SMALL, "--planners", "ompl-rrtstar@2s", "ompl-bitstar", "--ompl-budgets", "300it"])
    assert one.planners == ["ompl-rrtstar@2s", "ompl-bitstar@300it"]


@pytest.mark.parametrize("argv", [["--ompl-budgets", "0"], ["--ompl-budgets", "fast"], ["--ompl-seeds", "0"],
                                  ["--planners", "astar@1s"], ["--planners", "ompl-rrtstar@-1s"],
                                  ["--planners", "ompl-prmstar@300it"], ["--planners", "ompl"]])
def test_bad_ompl_arguments_exit_2(argv, tmp_path, capsys):
    assert bench_run.main([SMALL, *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err


def test_ompl_run_keys_hold_the_budget_and_seeds_pair_with_the_aco():
    from acoplan import Scenario
    from benchmarks.common import resolve_scenario

    args = bench_run.parse_args([SMALL, "--seeds", "4", "--planners", "aco-proposed", "ompl-rrtstar",
                                 "--ompl-budgets", "1", "5s", "300it", "--refine-seeds", "2"])
    ref = resolve_scenario(SMALL)
    b = bench_run.Benchmark(args, [ref], {ref.sha256: Scenario.load(SMALL)}, store=None)
    tasks = b.initial_tasks()
    raw = [t for t in tasks if t["stage"] == "raw"]
    ompl = [t for t in raw if t["planner"].startswith("ompl-")]
    assert len(ompl) == 3 * 3  # 3 budgets x min(4, 3) seeds
    assert len({t["key"] for t in raw}) == len(raw)  # the budget is part of the key
    # the longest wall-clock runs are scheduled first (makespan); the order changes no number
    assert [t["planner"] for t in tasks[:3]] == ["ompl-rrtstar@5s"] * 3
    aco = {t["seed_index"]: t["seed"] for t in raw if t["planner"] == "aco-proposed"}
    assert all(t["seed"] == aco[t["seed_index"]] for t in ompl)
    opts = {t["planner"]: t["options"] for t in ompl}
    assert opts["ompl-rrtstar@5s"] == {"time_s": 5.0, "max_iterations": None}
    assert opts["ompl-rrtstar@300it"] == {"time_s": None, "max_iterations": 300}
    assert b.refine_indices("ompl-rrtstar@1s") == range(2) and b.seed_indices("ompl-rrtstar@1s") == range(3)
    # 1 straight + aco: 4 raw + 4 spline + 2x2 refined; each OMPL spec: 3 raw + 3 spline + 2x2 refined
    assert b.total() == 1 + 12 + 3 * 10


def test_without_ompl_the_default_run_drops_the_references(monkeypatch, tmp_path):
    import acoplan.ompl_planners as op

    monkeypatch.setattr(op, "ompl_available", lambda: False)
    args = bench_run.parse_args([SMALL])
    assert not [p for p in args.planners if p.startswith("ompl")]
    assert args.ompl_dropped == ["ompl-rrtstar", "ompl-bitstar"]
    # asked for by name, they are a usage error
    assert bench_run.main([SMALL, "--planners", "ompl-rrtstar", "--out", str(tmp_path / "o")]) == 2


def test_a_planners_non_finite_success_is_a_failed_run_not_a_harness_error(monkeypatch):
    """A (plugin) planner that reports success with NaN in its path: the run is recorded as a failure it
    claimed free, so the statistics count it (it was a harness error, left out: a planner scored 8/8 where it
    had failed 4 of 12 worlds; an outside sweep)."""
    import acoplan
    from benchmarks.pipeline import plan_stage

    sc = acoplan.Scenario.load("simple")
    bad = np.vstack([sc.start_m, [np.nan, 1.0, 2.0], sc.goal_m])

    def fake_plan(problem, planner, seed=None, **kw):
        return acoplan.PlanResult(bad, 1.0, "success", "", planner)

    monkeypatch.setattr(acoplan, "plan", fake_plan)
    rec = plan_stage(sc, "nan-planner", 0)
    assert rec.claimed_free is True and rec.collision_free is False
    assert "non-finite" in rec.check_message and rec.status == "success"
