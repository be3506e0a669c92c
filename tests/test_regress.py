"""The path-quality regression check (benchmarks.regress).

One real run of the check on the bundled scenarios against data/baselines
(the CI gate, ~15-30 s with the Drake refinement); everything else reuses its
results or runs on tests/data/small.toml in a tmp baseline dir.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import shutil
from pathlib import Path

import pytest

from benchmarks import regress as R

DATA = Path(__file__).parent / "data"
SMALL = str(DATA / "small.toml")
BROKEN = DATA / "broken" / "not_toml.toml"


def run_main(capsys, *argv):
    rc = R.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------ the stored baselines
@pytest.fixture(scope="module")
def stored():
    """``python -m benchmarks.regress`` (defaults: simple complex jacksboro vs data/baselines), in-process.

    Returns the exit status, the printed output and every current result the
    check computed, so the other tests compare against them without re-running.
    """
    import contextlib
    import io

    results = {}
    real = R.run_metrics

    def spy(scenario, config=None, progress=None):
        res = real(scenario, config, progress)
        results[res["scenario"]["key"]] = res
        return res

    buf = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(buf):
        mp.setattr(R, "run_metrics", spy)
        rc = R.main([])
    return rc, buf.getvalue(), results


def test_stored_baselines_pass(stored):
    rc, out, results = stored
    print(out)
    assert rc == 0, out
    # the paper's two worlds and the real-terrain one under its ceiling
    assert set(results) == {"simple", "complex", "jacksboro"} == set(R.DEFAULT_SCENARIOS)
    assert "REGRESSED" not in out
    assert f"all {len(R.DEFAULT_SCENARIOS)} scenario(s) within tolerance" in out
    for name, res in results.items():
        base = R.load_baseline(R.baseline_path(name))
        # the check re-ran exactly the baseline's config, covering every planner and stage
        assert res["config"] == base["config"]
        subjects = set(res["metrics"])
        import acoplan

        assert {p for p in acoplan.planners() if not p.startswith("ompl")} <= subjects
        assert {"spline(aco-proposed)", "spline(astar)", "refine(astar)", "refine(aco-proposed)"} <= subjects


def test_baseline_files_document_config_hash_and_tolerances():
    for name in R.DEFAULT_SCENARIOS:
        path = R.baseline_path(name)
        assert path.parent.name == "baselines" and path.name == f"{name}.json"
        base = json.loads(path.read_text())
        assert base["format"] == R.FORMAT
        assert base["config"]["aco"]["n_iterations"] == 40  # the reduced, fixed budget is stated
        assert base["aco_configs"]["aco-proposed"]["n_iterations"] == 40
        sc, p = R._load_scenario(name)
        assert base["scenario"]["content_sha256"] == R.scenario_hashes(sc, p)["content_sha256"]
        assert len(base["scenario"]["sha256"]) == 64
        assert base["scenario"]["file"] == f"data/scenarios/{name}.toml"
        tol = base["tolerances"]
        assert "rule" in tol and tol["metrics"]["length_m/seeded"]["rel"] == 0.01
        assert all(t["why"] for t in tol["metrics"].values())


def _worse(base: dict, subject: str, metric: str, factor: float) -> dict:
    b = copy.deepcopy(base)
    b["metrics"][subject][metric] *= factor
    return b


def test_baseline_better_than_reality_regresses(stored):
    _, _, results = stored
    cur = results["simple"]
    base = R.load_baseline(R.baseline_path("simple"))
    edited = copy.deepcopy(base)
    edited["metrics"]["aco-proposed"]["length_m"] *= 0.98  # 2% better than reality: beyond +1%
    edited["metrics"]["astar"]["length_m"] *= 1 - 1e-5  # beyond rel 1e-6
    edited["metrics"]["refine(astar)"]["feasible_rate"] = 1.0
    edited["metrics"]["refine(astar)"]["min_clearance_m"] = cur["metrics"]["refine(astar)"]["min_clearance_m"] + 3
    rows = R.compare(edited, cur)
    table = R.format_table(rows)
    print(table)
    bad = {(r.subject, r.metric.split(" ")[0]) for r in rows if r.verdict == "REGRESSED"}
    assert ("aco-proposed", "length_m") in bad
    assert ("astar", "length_m") in bad
    assert ("refine(astar)", "min_clearance_m") in bad
    assert "REGRESSED" in table
    for col in ("metric", "baseline", "now", "tolerance", "verdict"):
        assert col in table.splitlines()[0]
    # restored: the real baseline passes
    assert not [r for r in R.compare(base, cur) if r.verdict == "REGRESSED"]


def test_baseline_worse_than_reality_is_improved_and_passes(stored):
    _, _, results = stored
    cur = results["complex"]
    base = R.load_baseline(R.baseline_path("complex"))
    edited = _worse(base, "aco-proposed", "length_m", 1.05)
    edited = _worse(edited, "aco-traditional", "iterations", 2.0)
    edited["metrics"]["astar"]["min_clearance_m"] -= 3.0
    rows = R.compare(edited, cur)
    verdicts = {(r.subject, r.metric.split(" ")[0]): r.verdict for r in rows}
    assert verdicts[("aco-proposed", "length_m")] == "IMPROVED"
    assert verdicts[("aco-traditional", "iterations")] == "IMPROVED"
    assert verdicts[("astar", "min_clearance_m")] == "IMPROVED"
    assert "REGRESSED" not in verdicts.values()


def test_weakened_config_regresses():
    """The library with a deliberately weak ACO (3 ants, 5 iterations) against the stored baseline."""
    base = R.load_baseline(R.baseline_path("simple"))
    cfg = R.RegressConfig.from_dict(base["config"])
    weak = dataclasses.replace(cfg, aco={"n_ants": 3, "n_iterations": 5}, spline_of=(), refine_from=())
    cur = R.run_metrics("simple", weak)
    rows = R.compare(base, cur)
    table = R.format_table(rows)
    print(table)
    bad = {(r.subject, r.metric.split(" ")[0]) for r in rows if r.verdict == "REGRESSED"}
    assert ("aco-proposed", "length_m") in bad
    assert ("aco-heuristic", "length_m") in bad
    # stages that did not run are missing, which is a regression too
    assert ("refine(astar)", "feasible_rate") in bad
    # A* does not depend on the ACO config: unchanged
    assert all(r.verdict == "OK" for r in rows if r.subject == "astar")
    assert "REGRESSED" in table
    assert R._notes(base, cur)  # the ACO config difference is spelled out


# ------------------------------------------------------------------ the CLI on a user's scenario
@pytest.fixture()
def small_baseline(tmp_path, capsys):
    bdir = tmp_path / "baselines"
    rc, out, err = run_main(capsys, SMALL, "--baseline-dir", bdir, "--update")
    assert rc == 0, err
    return bdir


def test_update_writes_baseline_then_check_passes(small_baseline, capsys):
    path = small_baseline / "small.json"
    assert path.is_file()
    base = json.loads(path.read_text())
    assert base["scenario"]["name"] == "small" and base["config"]["seeds"] == list(R.DEFAULT_CONFIG.seeds)
    rc, out, err = run_main(capsys, SMALL, "--baseline-dir", small_baseline)
    assert rc == 0, out + err
    assert "small: OK" in out and "REGRESSED" not in out
    # a second --update reports that nothing changed; --strict (every run at rel 1e-6) passes on this machine
    rc, out, err = run_main(capsys, SMALL, "--baseline-dir", small_baseline, "--update")
    assert rc == 0 and "no metric changed" in out
    rc, out, err = run_main(capsys, SMALL, "--baseline-dir", small_baseline, "--strict", "-q")
    assert rc == 0 and "(strict)" not in out and "REGRESSED" not in out, out


def test_update_with_own_planners_and_seeds(tmp_path, capsys):
    rc, out, err = run_main(capsys, SMALL, "--baseline-dir", tmp_path, "--update", "--planners", "astar",
                            "aco-proposed", "--seeds", "3,4", "--aco-iterations", "10")
    assert rc == 0, err
    base = json.loads((tmp_path / "small.json").read_text())
    assert base["config"]["planners"] == ["astar", "aco-proposed"]
    assert base["config"]["seeds"] == [3, 4] and base["config"]["aco"] == {"n_iterations": 10}
    assert set(base["per_seed"]["aco-proposed"]) == {"3", "4"}
    rc, out, err = run_main(capsys, SMALL, "--baseline-dir", tmp_path)
    assert rc == 0, out
    assert "not covered by this check: " in out and "astar-layered" in out


def test_edited_baseline_regresses_restored_passes_improvement_passes(small_baseline, capsys):
    path = small_baseline / "small.json"
    good = path.read_text()
    base = json.loads(good)
    better = copy.deepcopy(base)
    better["metrics"]["astar"]["length_m"] *= 0.99
    better["metrics"]["aco-proposed"]["success_rate"] = 1.0
    better["metrics"]["aco-proposed"]["length_m"] *= 0.95
    path.write_text(json.dumps(better))
    rc, out, err = run_main(capsys, SMALL, "--baseline-dir", small_baseline)
    regressed_out = out
    assert rc == 1
    assert "REGRESSED" in out and "REGRESSION in small" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("astar: length_m"))
    assert line.split()[-1] == "REGRESSED" and "rel 1e-06" in line
    # restored
    path.write_text(good)
    rc, out, err = run_main(capsys, SMALL, "--baseline-dir", small_baseline)
    assert rc == 0 and "REGRESSED" not in out
    # baseline worse than reality: IMPROVED, exit 0
    worse = copy.deepcopy(base)
    worse["metrics"]["astar"]["length_m"] *= 1.01
    worse["metrics"]["aco-proposed"]["length_m"] *= 1.10
    path.write_text(json.dumps(worse))
    rc, out, err = run_main(capsys, SMALL, "--baseline-dir", small_baseline)
    assert rc == 0, out
    line = next(ln for ln in out.splitlines() if ln.startswith("astar: length_m"))
    assert line.split()[-1] == "IMPROVED"
    assert "2 improved" in out
    # --update over it prints what changed
    rc, out, err = run_main(capsys, SMALL, "--baseline-dir", small_baseline, "--update")
    assert rc == 0 and "IMPROVED" in out and "astar: length_m" in out
    assert json.loads(path.read_text())["metrics"]["astar"] == base["metrics"]["astar"]
    print(regressed_out)  # shown with -s / on failure (after the last readouterr)


def test_changed_scenario_is_reported_not_a_regression(tmp_path, capsys):
    scen = tmp_path / "mine.toml"
    shutil.copy(SMALL, scen)
    bdir = tmp_path / "b"
    assert run_main(capsys, scen, "--baseline-dir", bdir, "--update")[0] == 0
    assert (bdir / "mine.json").is_file()
    # comments only: same content, compared, with a note
    scen.write_text(scen.read_text() + "\n# a comment\n")
    rc, out, err = run_main(capsys, scen, "--baseline-dir", bdir)
    assert rc == 0, err
    assert "content hash is unchanged" in out
    # content changed: exit 2, one line, says so
    scen.write_text(scen.read_text().replace("h_m = 300.0", "h_m = 310.0"))
    rc, out, err = run_main(capsys, scen, "--baseline-dir", bdir)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and "changed since the baseline" in err and "--update" in err
    assert "REGRESSED" not in out


@pytest.mark.parametrize("argv, needle", [
    ([SMALL, "--baseline-dir", "{tmp}/none"], "no baseline"),
    ([str(BROKEN), "--baseline-dir", "{tmp}"], "not valid TOML"),
    (["no-such-scenario"], "no such scenario"),
    ([SMALL, "--seeds", "0,1"], "only apply with --update"),
    ([SMALL, "--update", "--planners", "nope", "--baseline-dir", "{tmp}"], "unknown planner"),
    (["--bogus"], "unrecognized arguments"),
    ([SMALL, "--update", "--seeds", "a,b"], "comma-separated integers"),
    ([SMALL, "--update", "--aco-iterations", "0", "--baseline-dir", "{tmp}"], "n_iterations"),
    # an unusable --baseline-dir for --update: refused before the runs, not a traceback after them
    ([SMALL, "--update", "--baseline-dir", "{tmp}/afile/bl"], "cannot create the directory"),
    ([SMALL, "--update", "--baseline-dir", "{tmp}/afile"], "exists and is not a directory"),
    ([SMALL, "--update", "--baseline-dir", "{tmp}/dirs"], "small.json is a directory"),
])
def test_exit_2_one_line(argv, needle, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    (tmp_path / "afile").write_text("")
    (tmp_path / "dirs" / "small.json").mkdir(parents=True)
    rc, out, err = run_main(capsys, *argv)
    assert rc == 2, (out, err)
    assert len(err.strip().splitlines()) == 1, err
    assert needle in err
    assert not list(Path(tmp_path).glob("*.json"))


def test_unreadable_baseline_exit_2(tmp_path, capsys):
    (tmp_path / "small.json").write_text("{not json")
    rc, out, err = run_main(capsys, SMALL, "--baseline-dir", tmp_path)
    assert rc == 2 and "not valid JSON" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------ compare() semantics
def _one(base_val, now_val, metric="length_m", kind="exact", clearance=50.0):
    base = {"metrics": {"s": {metric: base_val}}, "kinds": {"s": kind}}
    cur = {"metrics": {"s": {metric: now_val}}, "kinds": {"s": kind}, "scenario": {"clearance_m": clearance}}
    (row,) = R.compare(base, cur)
    return row.verdict


def test_verdicts():
    # exact: rel 1e-6 both ways, float noise is OK
    assert _one(1000.0, 1000.0 * (1 + 1e-12)) == "OK"
    assert _one(1000.0, 1000.0 * (1 + 5e-7)) == "OK"
    assert _one(1000.0, 1000.0 * (1 + 2e-6)) == "REGRESSED"
    assert _one(1000.0, 999.0) == "IMPROVED"
    # seeded length: +1%
    assert _one(1000.0, 1009.0, kind="seeded") == "OK"
    assert _one(1000.0, 1011.0, kind="seeded") == "REGRESSED"
    # optimal iteration: +25%
    assert _one(20.0, 25.0, "iterations", "seeded") == "OK"
    assert _one(20.0, 26.0, "iterations", "seeded") == "REGRESSED"
    # rates: higher is better, must not drop
    assert _one(1.0, 6 / 7, "success_rate") == "REGRESSED"
    assert _one(6 / 7, 1.0, "success_rate") == "IMPROVED"
    assert _one(1.0, 1.0, "feasible_rate", "optimised") == "OK"
    # min clearance: floor at the scenario clearance and limited drop
    assert _one(53.0, 52.5, "min_clearance_m") == "OK"
    assert _one(53.0, 51.5, "min_clearance_m") == "REGRESSED"
    assert _one(51.0, 49.9, "min_clearance_m", "seeded") == "REGRESSED"  # below the floor
    assert _one(48.0, 47.0, "min_clearance_m", "seeded") == "OK"  # baseline below: only the drop rule
    assert _one(48.0, 42.0, "min_clearance_m", "seeded") == "REGRESSED"
    # unavailable values
    assert _one(1000.0, None) == "REGRESSED"
    assert _one(None, 1000.0) == "IMPROVED"


def test_missing_and_new_subjects():
    base = {"metrics": {"a": {"length_m": 1.0}}, "kinds": {"a": "exact"}}
    cur = {"metrics": {"b": {"length_m": 1.0}}, "kinds": {"b": "exact"}, "scenario": {"clearance_m": 1.0}}
    v = {r.subject: r.verdict for r in R.compare(base, cur)}
    assert v == {"a": "REGRESSED", "b": "NEW"}


def test_config_round_trip_and_validation():
    cfg = R.DEFAULT_CONFIG
    assert cfg.planners == ("aco-traditional", "aco-heuristic", "aco-heuristic-evaporation", "aco-proposed",
                            "aco-proposed-heading", "aco-proposed-ranges", "aco-best", "astar", "astar-layered")
    assert R.RegressConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    with pytest.raises(ValueError, match="unknown ACOConfig"):
        R.RegressConfig(aco={"n_antz": 3})
    with pytest.raises(ValueError, match="refine_seeds"):
        R.RegressConfig(seeds=(0, 1), refine_seeds=(5,))
    with pytest.raises(ValueError, match="unknown key"):
        R.RegressConfig.from_dict({"seedz": [0]})
