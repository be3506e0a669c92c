"""The warm-up: every part compiles, a completed one is recorded, the background one at the first world of
a cold cache fills the cache so that a later process loads the planners' kernels instead of compiling them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import acoplan.warmup as wu

ROOT = Path(__file__).resolve().parents[1]


def test_warmup_runs_every_part():
    lines = []
    seconds = wu.warm_up(log=lines.append, jobs=1)
    assert seconds > 0
    text = "\n".join(lines)
    for steps in wu.PARTS:
        for label, _ in steps:
            assert label in text
    assert wu.is_warm()


def test_warmup_rejects_bad_jobs():
    with pytest.raises(ValueError, match="jobs"):
        wu.warm_up(jobs=0)
    p = subprocess.run([sys.executable, "-m", "acoplan.warmup", "--jobs", "0"], capture_output=True, text=True,
                       cwd=ROOT)
    assert p.returncode == 2 and "--jobs" in p.stderr


def test_background_lock(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv(wu.ENV_BACKGROUND, "0")
    assert not wu.is_warm()
    assert wu.start_background() is False  # turned off
    monkeypatch.setenv(wu.ENV_BACKGROUND, "1")
    lock = tmp_path / wu._LOCK
    lock.write_text(f"{os.getpid()}\n")  # a live warm-up holds the lock
    assert wu.start_background() is False
    assert wu.wait_background(timeout_s=0.2) is False  # still "running"
    # a lock left by a process that is gone is not a running warm-up
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock.write_text(f"{dead.pid}\n")
    assert wu.wait_background(timeout_s=1.0) is True
    (tmp_path / wu._FAILED).write_text(wu._signature() + "\n")
    lock.unlink()
    assert wu.start_background() is False  # it failed for these sources: not again
    assert not lock.exists()
    (tmp_path / wu._MARK).write_text(wu._signature() + "\n")
    assert wu.is_warm() and wu.start_background() is False  # warm: nothing to do
    (tmp_path / wu._MARK).write_text("another version\n")
    assert not wu.is_warm()


_PLAN = """
import json, sys, time
import acoplan
from acoplan import astar, aco
from acoplan.warmup import _tiny
sc = _tiny()
acoplan.plan(sc, "astar")
acoplan.plan(sc, "aco-proposed", seed=0)
print(json.dumps({"astar_misses": sum(astar._astar_kernel.stats.cache_misses.values()),
                  "astar_hits": sum(astar._astar_kernel.stats.cache_hits.values()),
                  "colony_misses": sum(aco._colony.stats.cache_misses.values()),
                  "colony_hits": sum(aco._colony.stats.cache_hits.values())}))
"""


_FIRST_WORLD = """
import acoplan
from acoplan.warmup import _tiny
acoplan.world_for(_tiny()).grid  # a world's node values only: no planner kernel called here
"""


def test_background_warmup_fills_a_cold_cache(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=str(ROOT))
    env.pop(wu.ENV_BACKGROUND, None)
    first = subprocess.run([sys.executable, "-c", _FIRST_WORLD], env=env, capture_output=True, text=True, cwd=ROOT,
                           timeout=600)
    assert first.returncode == 0, first.stderr[-2000:]
    # the first world of the cold process started the background warm-up; wait for it
    assert wu.wait_background(timeout_s=600, cache_dir=tmp_path)
    assert (tmp_path / wu._MARK).is_file() and not (tmp_path / wu._LOCK).exists()
    second = subprocess.run([sys.executable, "-c", _PLAN], env=env, capture_output=True, text=True, cwd=ROOT,
                            timeout=600)
    assert second.returncode == 0, second.stderr[-2000:]
    st = json.loads(second.stdout.strip().splitlines()[-1])
    # every planner kernel the second process called came from the cache
    assert st["astar_misses"] == 0 and st["colony_misses"] == 0, st
    assert st["astar_hits"] >= 1 and st["colony_hits"] >= 1, st


def test_a_cache_in_numba_cache_dir_is_dropped_when_the_sources_change(tmp_path):
    """With NUMBA_CACHE_DIR the package's kernels are cached there (numba's locator: <folder>_<sha1 of its
    path>); the freshness stamp lives with them and a change of the sources drops them, as beside the
    sources (an outside audit: that cache was never dropped, and the stamp went into the source tree)."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), ACOPLAN_BACKGROUND_WARMUP="0")
    code = ("import numba.core.caching as C, acoplan, acoplan.astar as A\n"
            "from acoplan import _kernel_cache as K\n"
            "d = K._cache_dirs()\n"
            "assert str(d[0]) == C.UserProvidedCacheLocator(A._astar_kernel.py_func, A.__file__).get_cache_path()\n"
            "assert (d[0] / K._STAMP).read_text().strip() == K.sources_hash()\n"
            "print(d[0])\n")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    cache = Path(r.stdout.strip())
    (cache / "fake.nbi").write_text("x")
    (cache / "acoplan-kernels.stamp").write_text("another source hash\n")
    r = subprocess.run([sys.executable, "-c", "import acoplan"], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert not (cache / "fake.nbi").exists()
