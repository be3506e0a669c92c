"""trajopt.view in a real browser: headless Chromium renders the saved scene.

The scene of the small test world (terrain, the A* path, its refined
trajectory) is written to HTML; Chromium (Debian's package, software WebGL
through SwiftShader) opens it from disk and takes a screenshot, which must show
the terrain's colours over a good part of the window, the path's and the
trajectory's; the page's console must show no error. The screenshot stays at
results/test_view/scene.png (ACOPLAN_VIEW_ARTIFACTS overrides the folder), for
docs/figures/scene.png.

Console capture: headless Chromium logs every console message to stderr as
``INFO:CONSOLE`` whatever its level, so the test loads a copy of the page with a
small prelude that re-logs errors, warnings, uncaught exceptions and rejected
promises with a tag, and logs a tagged "ready" line once the WebGL canvas exists
(without that line the capture itself failed and the test says so).
"""

from __future__ import annotations

import base64
import os
import re
from pathlib import Path

import numpy as np
import pytest

from acoplan import Scenario

from conftest import small_dict

ROOT = Path(__file__).resolve().parent.parent
WINDOW = (1000, 700)
TAG = "ACOPLAN-CONSOLE"

PRELUDE = """<script>
(function () {
  var tag = "%s";
  ["error", "warn"].forEach(function (k) {
    var orig = console[k];
    console[k] = function () {
      try { console.log(tag + "-" + k.toUpperCase() + ": " + Array.prototype.map.call(arguments, String).join(" ")); }
      catch (e) {}
      return orig.apply(console, arguments);
    };
  });
  window.addEventListener("error", function (e) { console.log(tag + "-UNCAUGHT: " + e.message); });
  window.addEventListener("unhandledrejection", function (e) {
    console.log(tag + "-REJECTION: " + ((e.reason && e.reason.message) || e.reason));
  });
  window.addEventListener("load", function () {
    setTimeout(function () {
      var cs = Array.prototype.slice.call(document.querySelectorAll("canvas"));
      cs.sort(function (a, b) { return b.width * b.height - a.width * a.height; });
      var c = cs[0];  // the viewer's (the largest)
      console.log(tag + "-READY: canvas " + (c ? c.width + "x" + c.height : "missing"));
    }, 500);
  });
})();
</script>""" % TAG


def _artifacts() -> Path:
    d = Path(os.environ.get("ACOPLAN_VIEW_ARTIFACTS", ROOT / "results" / "test_view"))
    d.mkdir(parents=True, exist_ok=True)
    return d


@pytest.fixture(scope="module")
def scene():
    import acoplan
    from trajopt import Limits, refine

    sc = Scenario.from_dict(small_dict(), source="small-test")
    path = acoplan.plan(sc, "astar", seed=0).path
    traj = refine(sc, path, limits=Limits.from_scenario(sc))
    assert traj.feasible, traj.message
    return sc, path, traj


def _commands(text: str) -> bytes:
    """The scene's Meshcat commands (msgpack in base64 data URLs), concatenated."""
    return b"".join(base64.b64decode(b) for b in re.findall(r'fetch\("data:application/octet-binary;base64,'
                                                            r'([A-Za-z0-9+/=]+)"\)', text))


def test_scene_html_holds_every_object(scene, tmp_path):
    from trajopt.view import scene_html, write_scene_html

    sc, path, traj = scene
    bad = np.array([[1000.0, 1000.0, 510.0]])  # on the summit: a violation to mark
    out = write_scene_html(tmp_path / "sub" / "s.html", sc, paths={"astar": path, "spline(astar)": path},
                           trajectory=traj, violations=bad)
    assert out == tmp_path / "sub" / "s.html" and out.is_file()
    text = out.read_text(encoding="utf-8")
    assert "<script src=" not in text  # self-contained: nothing fetched from the network
    cmds = _commands(text)
    for obj in (b"/acoplan/terrain", b"/acoplan/paths/astar", b"/acoplan/paths/spline(astar)",
                b"/acoplan/trajectory", b"/acoplan/start", b"/acoplan/goal", b"/acoplan/violations"):
        assert obj in cmds, obj
    assert "clearance &lt; 30 m: 1 point(s)" in text
    # without violations: none marked, and the legend says the trajectory has none
    text2 = scene_html(sc, trajectory=traj)
    assert b"/acoplan/violations" not in _commands(text2)
    assert "no clearance violation" in text2


def test_violations_from_the_trajectory_samples(scene):
    """Given none, the violations are the samples whose certified clearance is below the scenario's."""
    from acoplan.collision import scenario_model
    from trajopt.view import _violations

    sc, path, traj = scene

    class Low:  # the trajectory pushed 40 m down: some samples come within 30 m of the terrain
        positions_m = traj.positions_m - [0.0, 0.0, 40.0]
        velocities_mps = traj.velocities_mps

    got = _violations(sc, Low(), None)
    exact = np.asarray(sc.terrain.clearance(Low.positions_m))
    assert len(got) == int((exact < sc.clearance_m - 1e-6).sum()) > 0
    assert (scenario_model(sc).values(got) < sc.clearance_m).all()
    assert len(_violations(sc, traj, None)) == 0  # the feasible one has none


def test_bad_arguments_are_named(scene):
    from trajopt.view import scene_html

    sc, path, traj = scene
    with pytest.raises(ValueError, match="vertical_exaggeration"):
        scene_html(sc, vertical_exaggeration=0)
    with pytest.raises(ValueError, match=r"paths\['p'\]"):
        scene_html(sc, paths={"p": np.zeros((3, 2))})
    with pytest.raises(TypeError, match="paths must be a dict"):
        scene_html(sc, paths=[path])
    with pytest.raises(ValueError, match="violations"):
        scene_html(sc, violations=np.zeros((2, 2)))
    with pytest.raises(TypeError, match="scenario"):
        scene_html("simple")


def test_the_terrain_mesh_is_decimated_to_the_budget():
    from trajopt.view import _terrain_mesh

    sc = Scenario.from_dict(small_dict(), source="small-test")
    for budget in (500, 5000):
        xs, ys, H = _terrain_mesh(sc, budget)
        assert 2 * (len(xs) - 1) * (len(ys) - 1) <= 1.3 * budget
        np.testing.assert_allclose(H, sc.terrain.height_grid(xs, ys))


def test_scene_renders_in_chromium(scene, tmp_path):
    from trajopt.view import find_chromium, screenshot

    if find_chromium() is None:
        pytest.skip("chromium is not installed (Debian: apt-get install -y chromium; .ci/run installs it)")
    from trajopt.view import _BACKGROUND, write_scene_html

    sc, path, traj = scene
    art = _artifacts()
    page = write_scene_html(art / "scene.html", sc, paths={"astar": path}, trajectory=traj)
    probe = tmp_path / "probe.html"
    probe.write_text(page.read_text(encoding="utf-8").replace("<head>", "<head>\n" + PRELUDE, 1),
                     encoding="utf-8")
    png = art / "scene.png"
    log = screenshot(probe, png, window=WINDOW).stderr

    console = [ln for ln in log.splitlines() if TAG in ln or "Uncaught" in ln or "ERROR:CONSOLE" in ln]
    ready = [ln for ln in console if f"{TAG}-READY" in ln]
    assert ready, f"the page's console was not captured (no ready line):\n{log[-3000:]}"
    m = re.search(r"canvas (\d+)x(\d+)", ready[0])
    assert m and int(m.group(1)) >= 0.9 * WINDOW[0], f"no viewer canvas filling the window: {ready[0]}"
    errors = [ln for ln in console if any(k in ln for k in (f"{TAG}-ERROR", f"{TAG}-UNCAUGHT", f"{TAG}-REJECTION",
                                                            "Uncaught", "ERROR:CONSOLE"))]
    assert not errors, "console errors:\n" + "\n".join(errors)

    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB"), dtype=float)
    assert img.shape[:2] == (WINDOW[1], WINDOW[0])
    px = img.reshape(-1, 3)
    bg = 255 * np.asarray(_BACKGROUND)
    not_bg = np.linalg.norm(px - bg, axis=1) > 6
    assert not_bg.mean() > 0.25, f"only {not_bg.mean():.1%} of the screenshot differs from the background"

    # the terrain's colours: matplotlib's "terrain" map from its greens (low ground) through tans and
    # browns (slopes) to white (summits), hillshaded; a blank, black or one-colour canvas has not both
    r, g, b = px[:, 0], px[:, 1], px[:, 2]
    green = not_bg & (g > r + 20) & (g > b + 10)
    brown = not_bg & (r >= g - 5) & (g > b + 15) & (r > 60)
    assert green.mean() > 0.03 and brown.mean() > 0.03, \
        f"terrain colours: {green.mean():.1%} green, {brown.mean():.1%} tan/brown pixels"
    rows, cols = np.nonzero(not_bg.reshape(img.shape[:2]))
    assert np.ptp(cols) > 0.5 * WINDOW[0] and np.ptp(rows) > 0.5 * WINDOW[1], "the scene is not framed"

    from acoplan.plots import planner_color
    from matplotlib.colors import to_rgb

    cyan = 255 * np.asarray(to_rgb(planner_color("astar")))
    path_px = int((np.linalg.norm(px - 0.85 * cyan, axis=1) < 45).sum())  # shaded tube: 0.72..1 of the colour
    fast = 255 * np.asarray(__import__("matplotlib").colormaps["turbo"](1.0)[:3])
    traj_px = int((np.linalg.norm(px - 0.85 * fast, axis=1) < 45).sum())
    assert path_px > 300, f"the A* path shows in {path_px} pixels"
    assert traj_px > 300, f"the trajectory (near v_max: turbo's dark red) shows in {traj_px} pixels"


def test_the_camera_turns_to_a_path_the_terrain_hides_from_the_default_view():
    """Two ridges along x with the path in the valley between them: from the default south-south-west
    view the near ridge hides the path (an outside sweep's screenshot showed only the ridge), so the view
    turns to one that sees it; over open ground the default stays."""
    from trajopt.view import _camera_direction, _camera_views

    xs = np.linspace(0.0, 5.0, 101)
    ys = np.linspace(0.0, 3.0, 61)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    ridges = 1.2 * (np.exp(-((Y - 1.0) / 0.25) ** 2) + np.exp(-((Y - 2.0) / 0.25) ** 2))
    tv = np.stack([X.ravel(), Y.ravel(), ridges.ravel()], axis=1)
    path = np.stack([np.linspace(0.2, 4.8, 50), np.full(50, 1.5), np.full(50, 0.11)], axis=1)
    target = np.array([2.5, 1.5, 0.4])
    default = _camera_views()[0]

    def hidden(d):
        cam = target + 8.0 * d
        t = np.linspace(0.02, 1.0, 200)
        ray = path[:, None, :] + t[None, :, None] * (cam - path)[:, None, :]
        inside = (ray[..., 0] >= 0) & (ray[..., 0] <= 5) & (ray[..., 1] >= 0) & (ray[..., 1] <= 3)
        h = 1.2 * (np.exp(-((ray[..., 1] - 1.0) / 0.25) ** 2) + np.exp(-((ray[..., 1] - 2.0) / 0.25) ** 2))
        return float((inside & (ray[..., 2] < h)).any(axis=1).mean())

    assert hidden(default) > 0.5
    d = _camera_direction(path, tv, len(xs), len(ys), target, 8.0)
    assert hidden(d) <= 0.05 and not np.allclose(d, default)
    flat = tv.copy()
    flat[:, 2] = 0.0
    assert np.allclose(_camera_direction(path, flat, len(xs), len(ys), target, 8.0), default)
