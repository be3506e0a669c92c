"""OMPL planners (acoplan.ompl_planners) on small scenarios built in code."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import acoplan
from acoplan import Scenario, check_path
from acoplan import ompl_planners as OP  # registers the planners even before planning.py imports it
from acoplan.collision import scenario_model
from conftest import dense_clearance_ok, small_dict

pytest.importorskip("ompl")

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def blocked():
    """The 2 km x 2 km x 600 m test world; its 500 m central peak blocks the straight line."""
    sc = Scenario.from_dict(small_dict(), source="ompl-small")
    assert not scenario_model(sc).segments_free(sc.start, sc.goal)[0]
    return sc


@pytest.fixture(scope="module")
def walled():
    """A wall of peaks higher than the world across x = 1000 m: no route exists."""
    d = small_dict()
    d["terrain"]["peaks"] = [{"x_m": 1000.0, "y_m": float(y), "h_m": 1500.0, "sx_m": 150.0, "sy_m": 250.0}
                             for y in np.arange(0.0, 2001.0, 250.0)]
    return Scenario.from_dict(d, source="ompl-wall")


def independent_dense_ok(sc, path, spacing=5.0):
    """Every 5 m along the path: z - height(x, y) >= clearance (the vertical gap bounds the distance)."""
    p = np.asarray(path)
    pts = [p[:1]]
    for a, b in zip(p[:-1], p[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        pts.append(a + np.linspace(0, 1, n + 1)[1:, None] * (b - a))
    q = np.vstack(pts)
    return bool((q[:, 2] - sc.terrain.height(q[:, 0], q[:, 1]) >= sc.clearance_m - 1e-9).all())


def assert_valid_path(sc, res):
    assert res.status == "success", res.message
    p = res.path
    assert p.ndim == 2 and p.shape[1] == 3 and len(p) >= 3  # the line is blocked: at least one turn
    assert np.array_equal(p[0], sc.start) and np.array_equal(p[-1], sc.goal)
    assert check_path(sc, p).collision_free
    assert dense_clearance_ok(sc, p)
    assert independent_dense_ok(sc, p)
    assert ((p >= 0) & (p <= sc.size)).all()
    seg = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
    assert res.length_m == pytest.approx(seg, rel=1e-12)
    assert res.length_m >= np.linalg.norm(sc.goal - sc.start)


def assert_history_ok(res):
    h = res.history
    assert h, "an anytime planner that succeeded records at least one best cost"
    costs = [e["best_cost_m"] for e in h]
    times = [e["time_s"] for e in h]
    assert all(set(e) == {"time_s", "best_cost_m", "iteration"} for e in h)
    assert all(b <= a for a, b in zip(costs, costs[1:]))
    assert all(b >= a for a, b in zip(times, times[1:]))
    assert all(math.isfinite(c) for c in costs)
    # the planner's final best is the last entry; simplification only shortens it
    assert costs[-1] == pytest.approx(res.info["planner_best_m"])
    assert res.length_m <= res.info["planner_best_m"] + 1e-6


@pytest.mark.parametrize("name", ["ompl-rrtstar", "ompl-bitstar"])
def test_anytime_planners_find_certified_paths(blocked, name):
    res = acoplan.plan(blocked, name, seed=0, time_s=0.5)
    assert_valid_path(blocked, res)
    assert_history_ok(res)
    assert res.planner == name and res.seed == 0
    info = res.info
    assert info["ompl_planner"] == {"ompl-rrtstar": "RRTstar", "ompl-bitstar": "BITstar"}[name]
    assert info["time_budget_s"] == 0.5 and info["terminated_by"] == "time"
    assert 0.5 <= info["solve_s"] < 1.5 and res.time_s >= info["solve_s"]
    assert info["iteration_source"] == "numIterations" and res.iterations <= info["iterations_run"]
    assert info["motion_checks"] > 0 and info["simplified"]
    # the A* grid path is a feasible reference, not a bound; the planners should come close to it or beat it
    assert res.length_m < 1.1 * acoplan.plan(blocked, "astar").length_m


def test_iteration_budget_is_deterministic(blocked):
    kw = dict(time_s=None, max_iterations=600)
    a = acoplan.plan(blocked, "ompl-rrtstar", seed=7, **kw)
    b = acoplan.plan(blocked, "ompl-rrtstar", seed=7, **kw)
    c = acoplan.plan(blocked, "ompl-rrtstar", seed=8, **kw)
    assert a.success and b.success and c.success
    assert a.info["terminated_by"] == "iterations" and a.info["iterations_run"] == 600
    assert np.array_equal(a.path, b.path) and a.length_m == b.length_m
    trace = [(e["best_cost_m"], e["iteration"]) for e in a.history]
    assert trace == [(e["best_cost_m"], e["iteration"]) for e in b.history]
    assert a.iterations == b.iterations == trace[-1][1]
    assert not np.array_equal(a.path, c.path)
    assert_valid_path(blocked, a)
    d = acoplan.plan(blocked, "ompl-bitstar", seed=7, **kw)
    e = acoplan.plan(blocked, "ompl-bitstar", seed=7, **kw)
    assert d.success and np.array_equal(d.path, e.path)


@pytest.mark.parametrize("name", ["ompl-rrtstar", "ompl-bitstar"])
def test_unreachable_goal_is_infeasible_within_budget(walled, name):
    res = acoplan.plan(walled, name, seed=0, time_s=0.3)
    assert res.status == "infeasible" and not res.success
    assert "found no path to the goal within the budget" in res.message
    assert res.path.shape == (0, 3) and res.length_m == math.inf
    assert res.history == () and res.iterations is None
    assert res.info["solve_s"] < 1.0 and res.time_s < 2.0
    # a budget of iterations is named once, and what ran beside it (an outside sweep: "2000 iterations, 2000
    # iterations, status ...")
    res = acoplan.plan(walled, name, seed=0, time_s=None, max_iterations=300)
    assert res.status == "infeasible"
    assert "(300 iterations, ran 300 iterations, status" in res.message, res.message


def test_generic_entry_and_names(blocked):
    res = acoplan.plan(blocked, "ompl", planner_name="PRM*", seed=0, time_s=0.2)
    assert res.planner == "ompl" and res.info["ompl_planner"] == "PRMstar"
    assert_valid_path(blocked, res)
    res = acoplan.plan(blocked, "ompl", planner_name="RRTConnect", seed=0, time_s=1.0, simplify=False)
    assert_valid_path(blocked, res)
    assert res.info["terminated_by"] == "planner" and not res.info["simplified"]
    for given, cls in [("RRT*", "RRTstar"), ("rrtstar", "RRTstar"), ("BIT*", "BITstar"), ("ompl-rrtconnect", "RRTConnect"),
                       ("FMT*", "FMT"), ("informed_rrt*", "InformedRRTstar"), ("kpiece1", "KPIECE1")]:
        assert OP.resolve_planner_name(given) == cls
    names = set(acoplan.planners())
    assert {"ompl", "ompl-rrtstar", "ompl-bitstar"} | {f"ompl-{k}" for k in OP.OMPL_PLANNERS} <= names
    assert {c for c, _ in OP.OMPL_PLANNERS.values()} <= set(OP.ompl_planner_names())


def test_unknown_and_unbound_names_and_bad_options(blocked):
    with pytest.raises(ValueError, match="unknown OMPL planner 'RRT-9000'.*available: .*RRTstar"):
        acoplan.plan(blocked, "ompl", planner_name="RRT-9000")
    with pytest.raises(ValueError, match="LBTRRT.*not exposed by the installed ompl"):
        acoplan.plan(blocked, "ompl", planner_name="LBTRRT")
    with pytest.raises(ValueError, match="needs planner_name"):
        acoplan.plan(blocked, "ompl")
    with pytest.raises(ValueError, match="give time_s or max_iterations"):
        acoplan.plan(blocked, "ompl-rrtstar", time_s=None)
    with pytest.raises(ValueError, match="time_s must be"):
        acoplan.plan(blocked, "ompl-rrtstar", time_s=-1.0)
    with pytest.raises(ValueError, match="time budget only"):
        acoplan.plan(blocked, "ompl-prmstar", max_iterations=10)
    with pytest.raises(ValueError, match="unknown planner option 'Rnage'.*Range"):
        acoplan.plan(blocked, "ompl-rrtstar", planner_options={"Rnage": 100.0})
    with pytest.raises(ValueError, match="no option 'tme_s'.*time_s"):
        acoplan.plan(blocked, "ompl-rrtstar", tme_s=1.0)


def test_planner_options_in_metres(blocked):
    res = acoplan.plan(blocked, "ompl-rrtstar", seed=0, time_s=None, max_iterations=400, simplify=False,
                       planner_options={"Range": 150.0, "GoalBias": 0.1})
    assert res.success and res.info["planner_options"] == {"Range": 150.0, "GoalBias": 0.1}
    assert np.linalg.norm(np.diff(res.path, axis=0), axis=1).max() <= 150.0 + 1e-6


def test_straight_line_free_returns_at_once():
    d = small_dict()
    d["terrain"]["peaks"] = [{"x_m": 1800.0, "y_m": 200.0, "h_m": 100.0, "sx_m": 100.0, "sy_m": 100.0}]
    sc = Scenario.from_dict(d)
    res = acoplan.plan(sc, "ompl-bitstar", time_s=5.0)
    assert res.success and res.path.shape == (2, 3) and res.time_s < 1.0
    assert res.length_m == pytest.approx(np.linalg.norm(sc.goal - sc.start))


def test_fast_checks_equal_the_model(blocked):
    model = scenario_model(blocked)
    pt, seg = OP._make_checks(model, blocked.size, True)
    rng = np.random.default_rng(0)
    lo, hi = -0.05 * blocked.size, 1.05 * blocked.size  # some points outside the box
    P = rng.uniform(lo, hi, (3000, 3))
    Q = np.clip(P + rng.normal(0.0, 300.0, P.shape), 0.0, blocked.size)
    inside = ((P >= 0) & (P <= blocked.size)).all(axis=1)
    want = model.points_free(P) & inside
    assert np.array_equal(np.array([pt(*p) for p in P]), want)
    assert 0.2 < want.mean() < 0.95
    P = np.clip(P, 0.0, blocked.size)
    want = model.segments_free(P, Q)
    assert np.array_equal(np.array([seg(*a, *b) for a, b in zip(P, Q)]), want)
    assert 0.1 < want.mean() < 0.95
    # and a run on the public methods agrees with the fast one
    a = acoplan.plan(blocked, "ompl-rrtstar", seed=3, time_s=None, max_iterations=300)
    b = acoplan.plan(blocked, "ompl-rrtstar", seed=3, time_s=None, max_iterations=300, fast_checks=False)
    assert np.array_equal(a.path, b.path)


def test_missing_ompl_gives_install_hint(blocked, monkeypatch):
    for mod in ("ompl", "ompl.base", "ompl.geometric", "ompl.util"):
        monkeypatch.setitem(sys.modules, mod, None)
    assert "ompl-rrtstar" in acoplan.planners()
    assert not OP.ompl_available()
    with pytest.raises(OP.OmplNotInstalledError, match=r"pip install 'acoplan\[ompl\]'") as exc:
        acoplan.plan(blocked, "ompl-rrtstar")
    assert isinstance(exc.value, ImportError)
    with pytest.raises(ImportError, match="install the ompl extra"):
        acoplan.plan(blocked, "ompl", planner_name="PRM*")


def test_no_leak_warnings_or_ompl_log_in_users_output(tmp_path):
    script = tmp_path / "use.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(REPO / "tests")!r})
        import acoplan, acoplan.ompl_planners
        from conftest import small_dict
        sc = acoplan.Scenario.from_dict(small_dict())
        for name in ("ompl-rrtstar", "ompl-bitstar", "ompl-aorrtc", "ompl-prmstar", "ompl-fmt"):
            r = acoplan.plan(sc, name, seed=1, time_s=0.2)
            print(name, r.status)
        try:
            acoplan.plan(sc, "ompl", planner_name="nope")
        except ValueError:
            print("ValueError")
        d = small_dict()
        d["terrain"]["peaks"] = [dict(x_m=1000.0, y_m=float(y), h_m=1500.0, sx_m=150.0, sy_m=250.0)
                                 for y in range(0, 2001, 250)]
        print(acoplan.plan(acoplan.Scenario.from_dict(d), "ompl-rrtstar", time_s=0.2).status)
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["ompl-rrtstar", "success", "ompl-bitstar", "success", "ompl-aorrtc", "success",
                                  "ompl-prmstar", "success", "ompl-fmt", "success", "ValueError", "infeasible"]
    assert out.stderr == "", out.stderr


def test_option_values_ompl_would_ignore_or_misread_are_refused(blocked):
    """(an outside sweep: a range <= 0 or NaN, a GoalBias outside [0, 1] or boolean, and truthy strings
    for the flags were accepted and silently had no effect or another one)"""
    for opts, says in (({"range": -5.0}, "positive length"), ({"range": 0.0}, "positive length"),
                       ({"range": float("nan")}, "finite"), ({"GoalBias": 2.0}, "[0, 1]"),
                       ({"GoalBias": True}, "not a boolean")):
        with pytest.raises(ValueError, match=re.escape(says)):
            acoplan.plan(blocked, "ompl-rrtstar", seed=0, time_s=0.2, planner_options=opts)
    for kw in ({"fast_checks": "no"}, {"simplify": 0}, {"verbose": "x"}, {"planner_options": [1]}):
        with pytest.raises(TypeError, match=next(iter(kw))):
            acoplan.plan(blocked, "ompl-rrtconnect", seed=0, time_s=0.2, **kw)
    ok = acoplan.plan(blocked, "ompl-rrtstar", seed=0, time_s=0.2, planner_options={"range": 300.0, "GoalBias": 0.2})
    assert ok.info["planner_options"] == {"Range": 300.0, "GoalBias": 0.2}
    # counts of samples: 0 made BIT* run for its whole budget to "no path" (an outside sweep)
    for planner, opts in (("ompl-bitstar", {"SamplesPerBatch": 0}), ("ompl-fmt", {"NumSamples": 0}),
                          ("ompl-fmt", {"NumSamples": -3})):
        with pytest.raises(ValueError, match="a count of at least 1"):
            acoplan.plan(blocked, planner, seed=0, time_s=0.2, planner_options=opts)
