"""Hostile scenario files and dicts: each is refused with one ScenarioError that
names the file and the key (or line), quickly, and never with another exception.

One test per case of the hostile-user report, plus the limits they led to.
"""

from __future__ import annotations

import copy
import math
import os
import pickle
import tomllib
from pathlib import Path

import pytest

from acoplan import Scenario, ScenarioError
from acoplan.paths import scenarios_dir
from acoplan.scenario import MAX_FILE_BYTES, Peak, Vehicle, World
from conftest import DATA, small_dict

BROKEN = DATA / "broken"
SIMPLE_TEXT = (scenarios_dir() / "simple.toml").read_text()


def refused(arg, *, source=None, **kw) -> ScenarioError:
    """The ScenarioError that loading ``arg`` (a path, or a dict) raises."""
    with pytest.raises(ScenarioError) as exc:
        if isinstance(arg, dict):
            Scenario.from_dict(arg, source=source or "hostile.toml")
        else:
            Scenario.load(arg, **kw)
    err = exc.value
    src = source or ("hostile.toml" if isinstance(arg, dict) else str(arg))
    assert err.problems and str(err).splitlines()[0] == err.problems[0]
    for p in err.problems:
        assert p.startswith(f"{src}: "), p
    return err


def write(tmp_path: Path, text: str | bytes, name: str = "hostile.toml") -> Path:
    f = tmp_path / name
    if isinstance(text, bytes):
        f.write_bytes(text)
    else:
        f.write_text(text)
    return f


def simple_with(old: str, new: str) -> str:
    assert old in SIMPLE_TEXT
    return SIMPLE_TEXT.replace(old, new, 1)


# -- numbers the parser or float() choke on ---------------------------------------------------------
@pytest.mark.parametrize("digits", [401, 5001])
def test_huge_integer_in_file_names_file_and_line(tmp_path, digits):
    # 401 digits overflow float(); 5001 exceed Python's int-from-str limit inside tomllib
    f = write(tmp_path, simple_with("h_m = 1200.0", "h_m = " + "9" * digits))
    err = refused(f)
    assert "line 11" in str(err) and f"{digits} digits" in str(err)


def test_huge_integer_in_dict_names_the_key():
    d = small_dict()
    d["terrain"]["peaks"][0]["h_m"] = 10**400  # float() would raise OverflowError
    d["mission"]["clearance_m"] = -(10**5000)  # repr() would raise ValueError
    err = refused(d)
    assert len(err.problems) == 2
    assert "terrain.peaks[0].h_m" in err.problems[0] and "401 digits" in err.problems[0]
    assert "mission.clearance_m" in err.problems[1] and "5001 digits" in err.problems[1]


@pytest.mark.parametrize("value", ["[" * 1000 + "]" * 1000, "{a=" * 1000 + "1" + "}" * 1000])
def test_deep_nesting_in_file_is_refused_before_the_parser(tmp_path, value):
    text = simple_with("[mission]\n", f"[mission]\njunk = {value}\n")
    line = text[: text.index("junk = ")].count("\n") + 1
    err = refused(write(tmp_path, text))
    assert f"line {line}: arrays or tables nested more than 16 deep" in str(err)


def test_deep_nesting_in_dict_is_refused_without_recursion_error():
    junk = []
    for _ in range(5000):
        junk = [junk]
    d = small_dict()
    d["mission"]["goal_m"] = junk
    err = refused(d)
    assert "mission.goal_m" in str(err) and "list of 3 numbers" in str(err)


def test_long_dotted_key_is_refused_before_the_parser(tmp_path):
    # 200 KB, one key of 100000 parts: tomllib takes minutes on it (quadratic)
    f = write(tmp_path, 'name = "x"\n' + "a" + ".a" * 99_999 + " = 1\n")
    assert f.stat().st_size > 200_000
    err = refused(f)
    assert "line 2" in str(err) and "dotted key of 100000 parts" in str(err)


def test_dotted_keys_of_a_few_parts_are_fine(tmp_path):
    text = simple_with("[world]\nsize_m = [10000.0, 10000.0, 2000.0]\ncell_m = 100.0\n",
                       "world.size_m = [10000.0, 10000.0, 2000.0]\nworld . 'cell_m' = 100.0\n")
    assert Scenario.load(write(tmp_path, text)).world == Scenario.load("simple").world


@pytest.mark.parametrize("key, value", [
    ("h_m", 2**63 - 1),
    ("x_m", 1e308),
    ("h_m", -1e308),
])
def test_absurd_peak_numbers_are_refused_at_load(tmp_path, key, value):
    old = {"h_m": "h_m = 1200.0", "x_m": "x_m = 2500.0"}[key]
    f = write(tmp_path, simple_with(old, f"{key} = {value!r}"))
    err = refused(f)
    assert len(err.problems) == 1 and f"terrain.peaks[0].{key}: must be at" in str(err)


def test_boolean_is_not_a_number():
    err = refused(small_dict(mission__clearance_m=True))
    assert "mission.clearance_m: expected a number, got True" in str(err)


# -- peaks ------------------------------------------------------------------------------------------
def test_far_peak_is_refused_not_dropped():
    d = small_dict()  # 2 km x 2 km world
    d["terrain"]["peaks"][1].update(x_m=100_000.0)
    err = refused(d)
    (msg,) = err.problems
    assert "terrain.peaks[1]:" in msg and "98000 m from the world" in msg and "no effect" in msg


def test_peak_just_outside_the_world_still_counts():
    d = small_dict()
    # 4 widths east of the world edge: exp(-16) * 300 m = 3e-5 m over the world, kept
    d["terrain"]["peaks"][1].update(x_m=2000.0 + 4 * 300.0)
    sc = Scenario.from_dict(d)
    assert sc.peaks[1].x_m == 3200.0
    assert sc.terrain.height(2000.0, 1500.0) > 1e-6


def test_peak_without_height_is_refused():
    d = small_dict()
    d["terrain"]["peaks"][2]["h_m"] = 0.0
    assert "terrain.peaks[2]: h_m = 0" in str(refused(d))


def test_missing_peaks_means_flat_ground(tmp_path):
    text = SIMPLE_TEXT.split("peaks = [")[0] + "[mission]" + SIMPLE_TEXT.split("[mission]")[1]
    sc = Scenario.load(write(tmp_path, text))
    assert sc.peaks == () and sc.peaks_array.shape == (0, 5)
    assert float(sc.terrain.height(5000.0, 5000.0)) == 0.0


def test_missing_terrain_table_is_an_error():
    d = small_dict()
    del d["terrain"]
    assert "hostile.toml: terrain: missing section" in str(refused(d))


def test_too_many_peaks():
    d = small_dict()
    d["terrain"]["peaks"] = d["terrain"]["peaks"][:1] * 10_001
    (msg,) = refused(d).problems
    assert "terrain.peaks: 10001 peaks, more than the limit of 10000" in msg


# -- every number range-checked -----------------------------------------------------------------------
@pytest.mark.parametrize("mutate, words", [
    (lambda d: d["world"].__setitem__("size_m", [2e6, 2000.0, 600.0]), "world.size_m[0]: must be at most 1e+06 m"),
    (lambda d: d["world"].__setitem__("cell_m", [0.01, 100.0, 100.0]),
     "world.cell_m: cell edge along x (0.01) is finer"),
    (lambda d: d["terrain"].__setitem__("base_m", -2e5), "terrain.base_m: must be at least -100000 m"),
    (lambda d: d["terrain"]["peaks"][0].__setitem__("sy_m", 2e7), "terrain.peaks[0].sy_m: must be at most 1e+07"),
    (lambda d: d["terrain"]["peaks"][0].__setitem__("sx_m", 0.5), "terrain.peaks[0].sx_m: must be at least 1 m"),
    (lambda d: d["terrain"]["peaks"][0].__setitem__("y_m", -2e7), "terrain.peaks[0].y_m: must be at least -1e+07"),
    (lambda d: d["mission"].__setitem__("clearance_m", 2e4), "mission.clearance_m: must be at most 10000 m"),
    (lambda d: d["mission"].__setitem__("clearance_m", -1.0), "mission.clearance_m: must be non-negative"),
    (lambda d: d["mission"].__setitem__("start_m", [math.inf, 1.0, 1.0]), "mission.start_m[0]: must be finite"),
    (lambda d: d["vehicle"].__setitem__("v_max_mps", 5000.0), "vehicle.v_max_mps: must be at most 1000 m/s"),
    (lambda d: d["vehicle"].__setitem__("a_max_mps2", 1e-9), "vehicle.a_max_mps2: must be at least 0.001"),
    (lambda d: d["vehicle"].__setitem__("min_turn_radius_m", 1e7), "vehicle.min_turn_radius_m: must be at most"),
    (lambda d: d["vehicle"].__setitem__("v_max_mps", -1.0), "vehicle.v_max_mps: must be positive"),
    (lambda d: d.__setitem__("name", "a\nb"), "name: contains control characters"),
    (lambda d: d.__setitem__("name", "n" * 300), "name: longer than 200 characters"),
])
def test_out_of_range_values_name_the_key(mutate, words):
    d = small_dict()
    mutate(d)
    (msg,) = refused(d).problems
    assert words in msg, msg


# -- collected problems ------------------------------------------------------------------------------
def test_three_mistakes_give_three_problems_in_one_error():
    f = BROKEN / "three_mistakes.toml"
    err = refused(f)
    assert len(err.problems) == 3
    assert str(err).splitlines() == list(err.problems)
    for key in ("world.cell_m", "mission.clearance_m", "vehicle.v_max_mps"):
        assert sum(f"{f}: {key}: " in p for p in err.problems) == 1, key


def test_geometry_problems_are_collected_with_the_others():
    d = small_dict()
    d["mission"]["start_m"] = [-5.0, 100.0, 100.0]   # outside
    d["mission"]["goal_m"] = [1000.0, 1000.0, 100.0]  # inside the central peak
    d["vehicle"]["v_max_mps"] = "fast"
    err = refused(d)
    assert len(err.problems) == 3
    assert "vehicle.v_max_mps" in err.problems[0]
    assert "mission.start_m: x = -5.0 is outside" in err.problems[1]
    assert "mission.goal_m" in err.problems[2] and "under the terrain" in err.problems[2]


def test_broken_world_skips_the_start_and_goal_checks():
    d = small_dict()
    d["world"]["size_m"] = [2000.0, "2 km", 600.0]
    d["mission"]["start_m"] = [5000.0, 5000.0, 5000.0]
    (msg,) = refused(d).problems
    assert "world.size_m[1]" in msg


def test_problem_lists_are_bounded():
    d = small_dict()
    d["terrain"]["peaks"] = [{"x_m": "x"} for _ in range(500)]  # 5 problems each
    err = refused(d)
    assert len(err.problems) == 100 and err.omitted == 2400
    assert str(err).endswith("(and 2400 more problems not listed)")


def test_unknown_key_suggests_the_right_one():
    d = small_dict()
    d["mission"]["clearence_m"] = d["mission"].pop("clearance_m")
    err = refused(d)
    assert "mission.clearence_m: unknown key (did you mean clearance_m?" in err.problems[0]
    assert err.problems[1] == "hostile.toml: mission.clearance_m: missing key"


def test_error_survives_pickling():  # benchmark workers send errors across processes
    err = refused(BROKEN / "three_mistakes.toml")
    back = pickle.loads(pickle.dumps(err))
    assert back.problems == err.problems and str(back) == str(err)


# -- names, paths and files --------------------------------------------------------------------------
def test_bare_name_means_bundled_even_if_cwd_has_that_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = (DATA / "small.toml").read_text()
    (tmp_path / "simple").write_text(text)
    (tmp_path / "simple.toml").write_text(text)
    for bare in ("simple", Path("simple")):
        sc = Scenario.load(bare)
        assert Path(sc.source) == scenarios_dir() / "simple.toml" and len(sc.peaks) == 10
    for path_like in ("./simple", "simple.toml", Path("simple.toml"), tmp_path / "simple"):
        mine = Scenario.load(path_like)
        assert Path(mine.source) == Path(path_like) and mine.world.size_m != sc.world.size_m


def test_unknown_bare_name_lists_known_names_and_how_to_give_a_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine").write_text(SIMPLE_TEXT)
    with pytest.raises(ScenarioError) as exc:
        Scenario.load("mine")
    (msg,) = exc.value.problems
    assert "mine: no such scenario (known names: complex, simple" in msg and "./mine" in msg


def test_oversized_file_is_refused_unread(tmp_path):
    f = write(tmp_path, SIMPLE_TEXT + "#" + "x" * MAX_FILE_BYTES + "\n")
    size = f.stat().st_size
    (msg,) = refused(f).problems
    assert f"file is {size} bytes, larger than the limit of {MAX_FILE_BYTES} bytes" in msg
    small = write(tmp_path, SIMPLE_TEXT, "ok.toml")
    assert "limit of 1000 bytes" in refused(small, max_bytes=1000).problems[0]


def test_directory_non_utf8_and_syntax_errors_name_the_file(tmp_path):
    d = tmp_path / "dir.toml"
    d.mkdir()
    assert "is a directory" in refused(d).problems[0]
    assert "not UTF-8" in refused(write(tmp_path, b'name = "\xff"\n', "bytes.toml")).problems[0]
    assert "not valid TOML" in refused(write(tmp_path, SIMPLE_TEXT + "v_max_mps = 1.0\n", "dup.toml")).problems[0]
    assert "byte-order mark" in refused(write(tmp_path, "\ufeff" + SIMPLE_TEXT, "bom.toml")).problems[0]
    assert "no such file" in refused(tmp_path / "absent.toml").problems[0]
    assert "usable path" in refused(str(tmp_path / "nul\0.toml")).problems[0]


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_device_file_is_not_read():
    assert "not a regular file" in refused(Path("/dev/zero")).problems[0]


@pytest.mark.parametrize("arg", [None, 123, b"simple", ["simple"]])
def test_load_wants_a_name_or_a_path(arg):
    with pytest.raises(TypeError) as exc:
        Scenario.load(arg)
    assert isinstance(exc.value, ScenarioError) and "name_or_path" in str(exc.value)


@pytest.mark.parametrize("arg", [None, [1, 2, 3], "simple", 4.0])
def test_from_dict_wants_a_mapping(arg):
    with pytest.raises(ScenarioError, match="expected a table \\(mapping\\) at top level"):
        Scenario.from_dict(arg)


# -- valid files keep working exactly as before ------------------------------------------------------
@pytest.mark.parametrize("name", ["simple", "complex"])
def test_bundled_scenarios_load_to_the_file_values(name):
    raw = tomllib.loads((scenarios_dir() / f"{name}.toml").read_text())
    sc = Scenario.load(name)
    assert sc.name == raw["name"] and sc.description == raw["description"]
    assert sc.world == World(tuple(raw["world"]["size_m"]), (raw["world"]["cell_m"],) * 3)
    assert sc.base_m == raw["terrain"]["base_m"]
    assert sc.peaks == tuple(Peak(**p) for p in raw["terrain"]["peaks"])
    assert sc.start_m == tuple(raw["mission"]["start_m"]) and sc.goal_m == tuple(raw["mission"]["goal_m"])
    assert sc.clearance_m == raw["mission"]["clearance_m"]
    assert sc.vehicle == Vehicle(**raw["vehicle"])
    assert sc.source == str(scenarios_dir() / f"{name}.toml")
    assert Scenario.from_dict(copy.deepcopy(sc.to_dict()), source=sc.source) == sc
    assert sc.with_cell(50.0).world.cell_m == (50.0, 50.0, 50.0)
    assert sc.replace(clearance_m=40.0).clearance_m == 40.0


def test_a_shortfall_below_5_cm_is_printed_with_its_digits():
    """A start a hair closer than the clearance (rounding) said 'closer ... by 0.0 m' (outside sweeps)."""
    from acoplan.scenario import _metres

    assert _metres(0.26) == "0.3" and _metres(3e-10) == "3e-10" and _metres(0.0) == "0.0" and _metres(-0.01) == "-0.01"
