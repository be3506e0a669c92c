"""Sweeps across worlds: the statistics, the executors (local pool, dask), a killed dask worker, and a
report that fits its scenario."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from benchmarks import executors as EX
from benchmarks import report, stats
from benchmarks import run as bench_run

REPO = Path(__file__).resolve().parents[1]
PLUGIN = REPO / "tests" / "plugins" / "weighted_astar.py"
TINY = (Path(__file__).parent / "test_families.py").read_text().split('TINY = """\\\n', 1)[1].split('"""', 1)[0]
#: fields of a record that must not depend on where it ran (timings do)
SAME = ("key", "status", "length_m", "path_m", "iterations", "collision_free", "seed", "min_clearance_m",
        "smoothness", "history_len")

try:
    import distributed  # noqa: F401

    HAVE_DASK = True
except ImportError:
    HAVE_DASK = False
needs_dask = pytest.mark.skipif(not HAVE_DASK, reason="needs dask.distributed (pip install 'acoplan[dask]')")


def cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "benchmarks.run", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


def index(out: Path) -> dict:
    runs = json.loads((out / "results.json").read_text())["runs"]
    out_ = {}
    for r in runs:
        r = dict(r, history_len=len(r.get("history") or ()))
        out_[(r["scenario"], r["label"], r["seed_index"])] = r
    return out_


def code(out: Path) -> dict:
    return json.loads((out / "results.json").read_text())["meta"]["code"]


# ------------------------------------------------------------------------- statistics

def table(scores, labels=("a", "b", "c"), stage="raw"):
    s = np.asarray(scores, dtype=float)
    W, L = s.shape
    return stats.StageTable(stage, list(labels), [f"w{i}" for i in range(W)], [f"w{i}" for i in range(W)], s,
                            s.copy(), np.ones((W, L), dtype=int), np.isfinite(s).astype(int))


def test_holm_matches_the_definition():
    adj = stats.holm([0.01, 0.04, 0.03])
    # sorted 0.01, 0.03, 0.04 -> 3*0.01, max(0.03, 2*0.03), max(0.06, 1*0.04)
    assert adj == pytest.approx([0.03, 0.06, 0.06])
    assert stats.holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])
    assert stats.holm([None, 0.2]) == [None, 0.2]


def test_friedman_and_ranks_agree_with_scipy():
    from scipy.stats import friedmanchisquare

    rng = np.random.default_rng(3)
    s = rng.uniform(1000, 2000, (15, 3))
    s[:, 2] *= 1.1
    t = table(s)
    fr = stats.friedman(t)
    ref = friedmanchisquare(*s.T)
    assert fr["n"] == 15 and fr["statistic"] == pytest.approx(ref.statistic) and fr["p"] == pytest.approx(ref.pvalue)
    rows = {r["label"]: r for r in stats.summary_rows(t)}
    from scipy.stats import rankdata

    assert rows["c"]["mean_rank"] == pytest.approx(rankdata(s, axis=1)[:, 2].mean())


def test_failures_rank_last_and_tie():
    s = [[1.0, math.inf, math.inf], [2.0, 3.0, math.inf], [5.0, 4.0, 6.0]]
    rows = {r["label"]: r for r in stats.summary_rows(table(s))}
    assert rows["a"]["mean_rank"] == pytest.approx((1 + 1 + 2) / 3)
    assert rows["b"]["mean_rank"] == pytest.approx((2.5 + 2 + 1) / 3)
    assert rows["c"]["mean_rank"] == pytest.approx((2.5 + 3 + 3) / 3)
    assert rows["c"]["worlds_solved"] == 1 and rows["a"]["best_on"] == 2


def test_relative_length_is_to_the_best_run_of_any_planner():
    s = np.array([[110.0, 100.0], [200.0, math.inf]])
    t = stats.StageTable("raw", ["a", "b"], ["w0", "w1"], ["w0", "w1"], s,
                         np.array([[105.0, 100.0], [190.0, math.inf]]), np.ones((2, 2), int), np.ones((2, 2), int))
    rel = t.relative()
    assert rel[0, 0] == pytest.approx(1.1) and rel[0, 1] == pytest.approx(1.0)
    assert rel[1, 0] == pytest.approx(200 / 190) and math.isinf(rel[1, 1])


def test_wilcoxon_on_log_ratios_with_holm_and_a_minimum_sample():
    from scipy.stats import wilcoxon

    rng = np.random.default_rng(1)
    base = rng.uniform(1000, 5000, 20)
    a = base * rng.uniform(0.90, 0.99, 20)  # A shorter on every world
    b = base
    c = base * rng.uniform(0.97, 1.03, 20)
    t = table(np.column_stack([a, b, c]))
    rows = stats.pairwise(t, [("a", "b"), ("c", "b")])
    ref = wilcoxon(np.log(a / b))
    assert rows[0]["p"] == pytest.approx(ref.pvalue) and rows[0]["a_better"] == 20
    assert rows[0]["p_holm"] == pytest.approx(min(1.0, 2 * min(rows[0]["p"], rows[1]["p"]))
                                              if rows[0]["p"] <= rows[1]["p"] else rows[0]["p"])
    assert rows[0]["verdict"].startswith("A shorter")
    assert rows[0]["median_ratio"] < 1
    # scale-free: multiplying one world's lengths changes nothing
    s2 = np.column_stack([a, b, c])
    s2[0] *= 100
    assert stats.pairwise(table(s2), [("a", "b")])[0]["p"] == pytest.approx(rows[0]["p"])
    # a failure on one side is the largest difference; on both a tie
    s3 = np.column_stack([a, b, c])
    s3[0, 0] = math.inf
    s3[1, :2] = math.inf
    r3 = stats.pairwise(table(s3), [("a", "b")])[0]
    assert r3["b_better"] == 1 and r3["ties"] == 0 and r3["n"] == 19  # both failed on world 1: not compared
    # below the minimum sample: numbers, no verdict
    small = stats.pairwise(table(np.column_stack([a, b, c])[:5]), [("a", "b")])[0]
    assert small["verdict"].startswith("no verdict") and small["p"] is not None


def test_performance_profile():
    s = [[1.0, 2.0], [3.0, 3.3], [2.0, math.inf], [math.inf, 5.0]]
    prof = stats.profile(table(s, ("a", "b")), taus=[1.0, 1.1, 2.0, 100.0])
    assert prof["n"] == 4
    assert list(prof["rho"]["a"]) == pytest.approx([0.75, 0.75, 0.75, 0.75])
    assert list(prof["rho"]["b"]) == pytest.approx([0.25, 0.5, 0.75, 0.75])


def test_the_pairs_that_matter():
    raw = ["aco-traditional", "aco-heuristic", "aco-heuristic-evaporation", "aco-proposed", "astar", "astar-layered"]
    pairs = stats.pairs_that_matter(raw, "raw")
    assert ("aco-proposed", "aco-traditional") in pairs and ("aco-proposed", "astar") in pairs
    assert ("aco-traditional", "astar-layered") in pairs and ("aco-traditional", "aco-traditional") not in pairs
    assert len(pairs) == 3 + 4 + 4
    ref = ["refined(straight)", "refined(astar)", "refined(spline(astar))", "refined(aco-proposed)",
           "refined(spline(aco-proposed))"]
    rp = stats.pairs_that_matter(ref, "refined")
    assert ("refined(aco-proposed)", "refined(straight)") in rp
    assert ("refined(spline(aco-proposed))", "refined(aco-proposed)") in rp and len(rp) == 4 + 2


# ------------------------------------------------------------------------- the report fits the scenario

def _meta(ref, seeds, planners):
    return {"command": "x", "date": "d", "hostname": "h", "cpuinfo": "c", "jobs": 1, "runs_total": 0,
            "executed_runs": 0, "reused_runs": 0, "wall_time_s": 0.0, "seeds": seeds, "planners": planners,
            "scenarios": [ref], "refine_seeds": 0, "notes": [], "stages": ["raw"]}


def _records(sha, name, seeds):
    recs = []
    for i in range(seeds):
        for p, length in (("aco-traditional", 2000.0 + i), ("aco-proposed", 1800.0 + i)):
            recs.append({"key": f"{p}{i}", "stage": "raw", "planner": p, "label": p, "scenario": name,
                         "scenario_hash": sha, "seed_index": i, "seed": i, "status": "success", "path_m": [[0, 0, 0]],
                         "collision_free": True, "length_m": length, "iterations": 20 - i, "history": [],
                         "config": {}, "deterministic": False})
    recs.append({"key": "astar", "stage": "raw", "planner": "astar", "label": "astar", "scenario": name,
                 "scenario_hash": sha, "seed_index": 0, "seed": None, "status": "success", "path_m": [[0, 0, 0]],
                 "collision_free": True, "length_m": 1900.0, "history": [], "config": {}, "deterministic": True})
    return recs


@pytest.mark.parametrize("seeds", [10, 2])
def test_the_paper_scenario_gets_the_paper_table_and_verdicts(seeds):
    from acoplan import Scenario
    from acoplan.paths import scenarios_dir
    from benchmarks.common import file_sha256

    path = scenarios_dir() / "simple.toml"
    sha = file_sha256(path)
    ref = {"name": "simple", "sha256": sha, "path": str(path)}
    md = report.summary_markdown(_meta(ref, seeds, ["aco-traditional", "aco-proposed", "astar"]),
                                 _records(sha, "simple", seeds), {sha: Scenario.load("simple")})
    assert "### 1. The paper's table" in md and "Paper: length (m) / iterations" in md and "Paper ratio" in md
    assert "1605.06" in md  # the paper's published figure for simple
    if seeds >= report.MIN_SEEDS_FOR_VERDICT:
        assert "| reproduces |" in md
    else:
        assert "reproduces |" not in md and f"no verdict: {seeds} seed(s) < 5" in md


def test_a_users_scenario_gets_no_paper_figures_and_no_reproduction_verdicts(tmp_path):
    from acoplan import Scenario
    from acoplan.paths import scenarios_dir
    from benchmarks.common import file_sha256

    # a copy of simple under the same name but with another goal: it is not the paper's scenario
    text = (scenarios_dir() / "simple.toml").read_text().replace("goal_m = [9700.0, 9700.0, 250.0]",
                                                                 "goal_m = [9600.0, 9700.0, 250.0]")
    path = tmp_path / "simple.toml"
    path.write_text(text)
    sha = file_sha256(path)
    ref = {"name": "simple", "sha256": sha, "path": str(path)}
    assert not report.is_paper_scenario(ref)
    for seeds in (10, 2):
        md = report.summary_markdown(_meta(ref, seeds, ["aco-traditional", "aco-proposed", "astar"]),
                                     _records(sha, "simple", seeds), {sha: Scenario.load(path)})
        assert "The paper's table" not in md and "Paper ratio" not in md and "Paper:" not in md
        assert "reproduce" not in md.lower().replace("not whether the paper is reproduced", "")
        assert "1605.06" not in md and "1725.53" not in md
        assert "Planners on `simple`" in md and "as hypotheses on `simple`" in md
        if seeds >= report.MIN_SEEDS_FOR_VERDICT:
            assert "| holds here |" in md
        else:
            assert "holds here |" not in md and "no verdict: 2 seed(s) < 5" in md


# ------------------------------------------------------------------------- executors

def test_parse_scheduler():
    assert EX.parse_scheduler("local", 2, False).kind == "local"
    s = EX.parse_scheduler("dask-local:3", 2, False)
    assert (s.kind, s.workers) == ("dask-local", 3)
    assert EX.parse_scheduler("dask-local", 4, False).workers == 4
    assert EX.parse_scheduler("dask-local:2", 2, True).workers == 2
    with pytest.raises(EX.SchedulerError):
        EX.parse_scheduler("dask-local:2", 3, True)
    s = EX.parse_scheduler("dask://node17:8786", 1, False)
    assert (s.kind, s.address) == ("dask", "tcp://node17:8786")
    assert EX.parse_scheduler("tcp://127.0.0.1:1234", 1, False).address == "tcp://127.0.0.1:1234"
    for bad in ("dask", "dask://host", "slurm", "dask-local:x", "dask-local:0"):
        with pytest.raises(EX.SchedulerError):
            EX.parse_scheduler(bad, 2, False)


def _t(world, i):
    return {"scenario": {"sha256": world}, "key": f"{world}{i}"}


def test_the_queue_keeps_each_world_on_one_worker():
    q = EX.TaskQueue([_t(w, i) for w in "ABC" for i in range(3)], steal_min=3)
    live = {"s0", "s1"}
    assert q.pop_for("s0", live)["key"] == "A0"
    assert q.pop_for("s1", live)["key"] == "B0"  # not A: s0 is on it
    assert q.pop_for("s0", live)["key"] == "A1"
    q.extend([_t("A", 9)])  # a dependent of a world goes to the worker that built it
    assert [q.pop_for("s0", live)["key"] for _ in range(2)] == ["A2", "A9"]
    assert q.pop_for("s0", live)["key"] == "C0"  # A done: the next world nobody is on
    assert q.pop_for("s1", live)["key"] == "B1"
    # s1 has B1 left to do... s0 helps with another worker's world only if it has many tasks ready
    assert [q.pop_for("s0", live)["key"] for _ in range(2)] == ["C1", "C2"]
    assert q.pop_for("s0", live) is None  # B has 1 task ready: s1 will do it
    assert q.pop_for("s0", live, force=True)["key"] == "B2"
    # a dead worker's worlds are anyone's
    q2 = EX.TaskQueue([_t("A", i) for i in range(2)])
    q2.pop_for("tcp://x:1#0", {"tcp://x:1"})
    assert q2.pop_for("tcp://y:2#0", {"tcp://y:2"})["key"] == "A1"


CRASHER = '''
import os
from acoplan import register_planner


@register_planner("crash-now", "ends its process (a crash in native code, for tests)", deterministic=True)
def crash(problem, seed=None):
    os._exit(3)
'''


def _task(planner, key):
    from benchmarks.common import file_sha256

    small = REPO / "tests" / "data" / "small.toml"
    return {"key": key, "stage": "raw", "planner": planner, "label": planner, "seed": None, "seed_index": 0,
            "source_key": None, "config": {}, "deterministic": True, "options": {},
            "scenario": {"name": "small", "path": str(small), "sha256": file_sha256(small)}}


def test_a_local_worker_that_dies_costs_only_its_run(tmp_path):
    """--jobs 2: a run whose worker process dies is lost (an error record in the harness); a fresh process
    takes the slot's next run, and the other worker is untouched."""
    plugin = tmp_path / "crasher.py"
    plugin.write_text(CRASHER)
    from acoplan.planning import load_plugin

    load_plugin(str(plugin))
    ex = EX.LocalExecutor(2, plugins=(str(plugin),))
    try:
        s0, s1 = ex.slots()
        other = ex.submit(s1, _task("astar", "k1"))
        assert ex.result(other)["status"] == "success"
        pid_other = [p.pid for p in ex.processes()]
        with pytest.raises(EX.WorkerLost):
            ex.result(ex.submit(s0, _task("crash-now", "k0")))
        again = ex.result(ex.submit(s0, _task("astar", "k2")))
        assert again["status"] == "success" and again["key"] == "k2"
        assert ex.result(ex.submit(s1, _task("astar", "k3")))["status"] == "success"
        assert set(pid_other) & {p.pid for p in ex.processes()}  # s1's process lived on
    finally:
        ex.close()


def test_runs_queued_behind_a_dying_run_are_handed_out_again(tmp_path):
    """Two runs in flight on one local worker (LocalExecutor.depth): when the process dies in the first,
    the first is the lost run and the second, which never started, is requeued, in whichever order
    the results are read; a run that finished before the death keeps its result."""
    plugin = tmp_path / "crasher.py"
    plugin.write_text(CRASHER)
    from acoplan.planning import load_plugin

    load_plugin(str(plugin))
    assert EX.LocalExecutor.depth >= 2
    for read_queued_first in (False, True):
        ex = EX.LocalExecutor(1, plugins=(str(plugin),))
        try:
            (s0,) = ex.slots()
            done = ex.submit(s0, _task("astar", "k0"))
            crash = ex.submit(s0, _task("crash-now", "k1"))
            queued = ex.submit(s0, _task("astar", "k2"))
            ex.wait([done, crash, queued], timeout=120)
            while not (done.done() and crash.done() and queued.done()):
                ex.wait([f for f in (done, crash, queued) if not f.done()], timeout=60)
            first, second = (queued, crash) if read_queued_first else (crash, queued)
            assert ex.result(done)["status"] == "success"
            errs = []
            for h in (first, second):
                try:
                    ex.result(h)
                    errs.append(None)
                except (EX.WorkerLost, EX.TaskRequeued) as exc:
                    errs.append(type(exc))
            kinds = dict(zip((first, second), errs))
            assert kinds[crash] is EX.WorkerLost and kinds[queued] is EX.TaskRequeued
            assert ex.result(ex.submit(s0, _task("astar", "k3")))["status"] == "success"  # a fresh process
        finally:
            ex.close()


@pytest.fixture(scope="module")
def family_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("fam") / "tiny.toml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="module")
def sweeps(family_file, tmp_path_factory):
    """The same sweep (with a --plugin planner) on --jobs 1, --jobs 2 and, with dask, dask-local:2."""
    base = tmp_path_factory.mktemp("sweeps")
    common = [family_file, "--worlds", "0:3", "--quick", "--planners", "aco-proposed", "astar",
              "demo-random-detour", "--plugin", PLUGIN, "--stages", "raw", "spline", "--no-plots"]
    outs = {}
    for name, extra in (("jobs1", ["--jobs", "1"]), ("jobs2", ["--jobs", "2"])) + (
            (("dask", ["--scheduler", "dask-local:2"]),) if HAVE_DASK else ()):
        out = base / name
        r = cli(*common, *extra, "--out", out)
        assert r.returncode == 0, r.stderr[-3000:]
        outs[name] = (out, r)
    return outs, common


def _same(a: Path, b: Path):
    ia, ib = index(a), index(b)
    assert ia.keys() == ib.keys() and len(ia) == 3 * (2 + 1 + 2) * 2
    same_code = code(a) == code(b)  # the working tree may change between two runs (keys hold the code)
    for k in ia:
        for f in SAME:
            if f == "key" and not same_code:
                continue
            assert ia[k].get(f) == ib[k].get(f), (k, f)
    assert all(r["status"] != "error" for r in ia.values())


def test_local_jobs_1_and_2_give_identical_records(sweeps):
    outs, _ = sweeps
    _same(outs["jobs1"][0], outs["jobs2"][0])


@needs_dask
def test_dask_local_gives_the_records_of_the_local_pool_and_resumes(sweeps):
    outs, common = sweeps
    out, r = outs["dask"]
    assert "--scheduler dask-local:2 (dask.distributed" in r.stdout
    _same(outs["jobs1"][0], out)
    m = json.loads((out / "results.json").read_text())["meta"]
    assert m["scheduler"] == "dask-local:2" and "LocalCluster" in m["executor"]
    # the plugin planner ran on the dask workers
    assert any(k[1] == "demo-random-detour" for k in index(out))
    # resume: nothing is redone, whichever scheduler reads the log
    r2 = cli(*common, "--scheduler", "dask-local:2", "--out", out)
    assert r2.returncode == 0, r2.stderr[-2000:]
    m2 = json.loads((out / "results.json").read_text())["meta"]
    if code(out) == m["code"]:
        assert m2["executed_runs"] == 0 and m2["reused_runs"] == m["runs_total"]
    r3 = cli(*common, "--jobs", "2", "--out", out)
    assert r3.returncode == 0, r3.stderr[-2000:]
    m3 = json.loads((out / "results.json").read_text())["meta"]
    if m3["code"] == m["code"]:
        assert m3["executed_runs"] == 0


SLEEPY = '''
import time
from acoplan import PlanResult, register_planner
from acoplan.astar import astar_nodes


@register_planner("sleepy-astar", "A*, after a nap (a slow stochastic planner for tests)", deterministic=False,
                  graph="grid26")
def sleepy(problem, seed=None):
    time.sleep(0.3)
    g = problem.get("grid26")
    nodes, cost, _ = astar_nodes(g)
    return PlanResult(g.path_from_nodes(nodes), float(cost), "success", "A* after a nap", "sleepy-astar", seed=seed)
'''


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


@needs_dask
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("n_workers", [2, 1])
def test_a_killed_dask_worker_loses_no_run(family_file, tmp_path, n_workers):
    """A LocalCluster(n_workers, threads_per_worker=1, processes=True); the sweep runs against it as an
    existing cluster (dask://); one worker process is SIGKILLed mid-sweep. The sweep completes, every run is
    recorded exactly once, none is an error. With one worker (an outside sweep: the sweep waited for ever)
    its nanny restarts it at a new address, and the runs dask left waiting for the dead one are handed out
    again."""
    from distributed import Client, LocalCluster

    plugin = tmp_path / "sleepy_plugin.py"
    plugin.write_text(SLEEPY)
    out = tmp_path / "o"
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    client = Client(cluster)
    proc = None
    try:
        addr = cluster.scheduler_address.replace("tcp://", "dask://")
        proc = subprocess.Popen(
            [sys.executable, "-m", "benchmarks.run", str(family_file), "--worlds", "0:3", "--planners",
             "sleepy-astar", "--seeds", "8", "--stages", "raw", "--plugin", str(plugin), "--no-plots",
             "--scheduler", addr, "--out", str(out)],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        log = out / "runs.jsonl"
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()[1][-3000:]
            if log.exists() and len(log.read_bytes().splitlines()) >= 3:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the sweep logged no run in time")
        pids = client.run(os.getpid)
        victim = sorted(pids.values())[0]
        os.kill(victim, signal.SIGKILL)
        assert proc.poll() is None, "the sweep ended before a worker could be killed"
        done_before = len(log.read_bytes().splitlines())
        stdout, stderr = proc.communicate(timeout=600)
        assert proc.returncode == 0, stderr[-3000:]
        assert not _alive(victim)
        lines = [json.loads(ln) for ln in log.read_bytes().splitlines()]
        keys = [r["key"] for r in lines]
        assert len(lines) == 3 * 8 and len(set(keys)) == len(keys), "every run recorded exactly once"
        assert all(r["status"] == "success" for r in lines), [r["message"] for r in lines if r["status"] != "success"]
        assert done_before < len(lines)
        assert {r["scenario"] for r in lines} == {"tiny-0", "tiny-1", "tiny-2"}
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        client.close()
        cluster.close()


@needs_dask
def test_an_unreachable_scheduler_is_a_usage_error(family_file, tmp_path):
    r = cli(family_file, "--worlds", "0:1", "--planners", "astar", "--stages", "raw", "--no-plots",
            "--scheduler", "dask://127.0.0.1:1", "--out", tmp_path / "o", timeout=120)
    assert r.returncode == 2
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("python -m benchmarks.run: error:")]
    assert len(err) == 1 and "cannot connect to the dask scheduler" in err[0], r.stderr[-2000:]
    assert "Traceback" not in r.stderr
