"""The exported missions read back by the real clients: pymavlink, MAVSDK, and pyproj for the coordinates.

One real mission, made once for the module: the bundled jacksboro world (a USGS DEM in
UTM zone 16N, with a 120 m ceiling above ground), planned with A*, refined, reduced to
waypoints and exported by ``trajopt.mission`` (without the views).

* pymavlink's ``MAVWPLoader`` reads the ``.waypoints`` file (QGC WPL 110);
* MAVSDK (the native binding, mavsdk >= 4) imports the ``.plan`` with
  ``MissionRaw.import_qgroundcontrol_mission_from_string`` and uploads it over MAVLink on
  loopback UDP to a ``MissionRawServer`` of a second MAVSDK instance configured as the
  autopilot, in this process; the items the server receives must be the exported ones.
  Every wait has a timeout (no test can hang);
* the latitudes and longitudes are checked against pyproj directly (the world's CRS to
  EPSG:4326), not through acoplan.geo.
"""

from __future__ import annotations

import csv
import json
import math
import socket
import threading

import numpy as np
import pytest

from acoplan import export
from acoplan.geo import frame_of

#: seconds: MAVSDK discovers the other instance within about one heartbeat (1 s)
DISCOVERY_TIMEOUT_S = 10.0
UPLOAD_TIMEOUT_S = 20.0


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    from trajopt.mission import run_mission

    out = tmp_path_factory.mktemp("jacksboro_mission")
    run = run_mission("jacksboro", out, planner="astar", seed=0, tolerance_m=10.0, view=False)
    assert run.ok, run.why
    assert {"mission.plan", "mission.waypoints", "trajectory.csv"} <= set(run.files)
    return run, out


def _exported_lla(run) -> np.ndarray:
    """(lon, lat, alt) of the waypoints, by pyproj directly from the world's CRS."""
    from pyproj import Transformer

    fr = frame_of(run.scenario)
    p = run.waypoints.positions_m
    lon, lat = Transformer.from_crs(fr.crs, "EPSG:4326", always_xy=True).transform(p[:, 0] + fr.origin_x,
                                                                                   p[:, 1] + fr.origin_y)
    return np.column_stack([lon, lat, p[:, 2]])


def test_the_mission_is_certified(mission):
    run, _ = mission
    wp = run.waypoints
    assert wp.certified and wp.check.collision_free
    assert wp.max_deviation_m <= 10.0
    assert 2 < wp.count < 100
    assert frame_of(run.scenario).crs == "EPSG:32616"


def test_pymavlink_reads_the_waypoints_file(mission):
    from pymavlink import mavwp

    run, out = mission
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(out / "mission.waypoints"))
    wp = run.waypoints
    expected = export.mission_items(run.scenario, wp)
    assert n == loader.count() == len(expected) + 1  # the home, then the mission's items
    home = loader.wp(0)
    assert home.seq == 0 and home.command == 16 and home.frame == 0 and home.current == 1
    assert [loader.wp(k).command for k in range(1, n)] == [it["command"] for it in expected]
    speeds = [loader.wp(k).param2 for k in range(1, n) if loader.wp(k).command == 178]
    assert speeds[0] <= run.scenario.vehicle.v_max_mps and max(speeds) <= run.scenario.vehicle.v_max_mps
    lla = _exported_lla(run)
    items = [loader.wp(k) for k in range(1, n) if loader.wp(k).command == 16]
    assert len(items) == wp.count
    got = np.array([[it.y, it.x, it.z] for it in items])  # x latitude, y longitude
    assert all(it.command == 16 and it.frame == 0 for it in items)  # NAV_WAYPOINT, absolute altitude
    np.testing.assert_allclose(got[:, :2], lla[:, :2], rtol=0, atol=1e-7)
    np.testing.assert_allclose(got[:, 2], lla[:, 2], rtol=0, atol=0.01)
    np.testing.assert_allclose([it.param2 for it in items], wp.acceptance_radius_m, atol=1e-3)
    # the home is the start's place, on the ground
    assert (home.x, home.y) == pytest.approx((lla[0, 1], lla[0, 0]), abs=1e-7)
    ground = float(run.scenario.terrain.height(wp.positions_m[:1, 0], wp.positions_m[:1, 1])[0])
    assert home.z == pytest.approx(ground, abs=0.01)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _same_item(a, b) -> bool:
    def eq(x, y):
        return (math.isnan(x) and math.isnan(y)) or x == y

    return (a.seq, a.frame, a.command, a.autocontinue, a.x, a.y, a.mission_type) == \
        (b.seq, b.frame, b.command, b.autocontinue, b.x, b.y, b.mission_type) \
        and all(eq(float(getattr(a, f)), float(getattr(b, f))) for f in ("param1", "param2", "param3", "param4", "z"))


def test_mavsdk_imports_the_plan_and_uploads_it_to_an_autopilot(mission):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw
    from mavsdk.plugins.mission_raw_server import MissionRawServer

    run, out = mission
    plan_text = (out / "mission.plan").read_text()
    expected = export.mission_items(run.scenario, run.waypoints)
    lla = _exported_lla(run)

    port = _free_udp_port()
    autopilot = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    station = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert int(autopilot.add_any_connection(f"udpin://127.0.0.1:{port}")) == 0
        assert int(station.add_any_connection(f"udpout://127.0.0.1:{port}")) == 0
        server = MissionRawServer(autopilot.server_component())
        received, done = [], threading.Event()

        def incoming(result, plan, *_):
            received.append((result, plan))
            done.set()

        handle = server.subscribe_incoming_mission(incoming)
        system = station.first_autopilot(DISCOVERY_TIMEOUT_S)
        assert system is not None, f"no autopilot discovered on udp port {port} within {DISCOVERY_TIMEOUT_S} s"
        raw = MissionRaw(system)
        data = raw.import_qgroundcontrol_mission_from_string(plan_text)
        items = list(data.mission_items)
        # what MAVSDK imported is what was exported
        assert len(items) == len(expected)
        for it, ex in zip(items, expected):
            assert (it.seq, it.frame, it.command, it.autocontinue) == (ex["seq"], ex["frame"], ex["command"], 1)
            for k in range(3):
                assert getattr(it, f"param{k + 1}") == pytest.approx(ex["params"][k], abs=1e-3)
        wps = [it for it in items if it.command == 16]
        assert len(wps) == run.waypoints.count
        got = np.array([[it.y * 1e-7, it.x * 1e-7, it.z] for it in wps])  # MISSION_ITEM_INT: degE7
        np.testing.assert_allclose(got[:, :2], lla[:, :2], rtol=0, atol=1e-7)
        np.testing.assert_allclose(got[:, 2], lla[:, 2], rtol=0, atol=0.01)
        assert all(math.isnan(it.param4) for it in wps)  # yaw: the autopilot's own

        uploaded, up_done = [], threading.Event()

        def upload_result(result, *_):
            uploaded.append(result)
            up_done.set()

        raw.upload_mission_async(items, upload_result)
        assert up_done.wait(UPLOAD_TIMEOUT_S), f"the upload did not finish within {UPLOAD_TIMEOUT_S} s"
        assert uploaded[0].name == "SUCCESS", uploaded[0]
        assert done.wait(UPLOAD_TIMEOUT_S), "the autopilot received no mission"
        result, plan = received[0]
        assert result.name == "SUCCESS", result
        got_items = list(plan.mission_items)
        assert len(got_items) == len(items)
        bad = [(a, b) for a, b in zip(got_items, items) if not _same_item(a, b)]
        assert not bad, f"the autopilot received other items: {bad[0][0]} != {bad[0][1]}"
        server.unsubscribe_incoming_mission(handle)
    finally:
        station.destroy()
        autopilot.destroy()


def test_latitudes_and_longitudes_match_pyproj(mission):
    """The CSV's and the .plan's coordinates against a direct pyproj conversion from EPSG:32616."""
    from pyproj import Transformer

    run, out = mission
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    col = {h: np.array([float(r[i]) for r in rows[1:]]) for i, h in enumerate(head)}
    fr = frame_of(run.scenario)
    tf = Transformer.from_crs("EPSG:32616", "EPSG:4326", always_xy=True)
    lon, lat = tf.transform(col["x_m"] + fr.origin_x, col["y_m"] + fr.origin_y)
    np.testing.assert_allclose(col["lat_deg"], lat, rtol=0, atol=1e-9)
    np.testing.assert_allclose(col["lon_deg"], lon, rtol=0, atol=1e-9)
    # the start is the scenario file's start_lonlat_alt
    assert (col["lon_deg"][0], col["lat_deg"][0], col["alt_amsl_m"][0]) == pytest.approx((-84.31598, 36.51791, 567.0),
                                                                                       abs=1e-7)
    plan = json.loads((out / "mission.plan").read_text())
    wps = [it for it in plan["mission"]["items"] if it["command"] == 16]
    lla = _exported_lla(run)
    np.testing.assert_allclose([[it["params"][5], it["params"][4]] for it in wps], lla[:, :2], rtol=0, atol=1e-8)
    meta = json.loads((out / "trajectory.json").read_text())
    assert meta["frame"]["geographic"]["crs"] == "EPSG:32616"
    assert meta["limits"]["max_agl_m"] == run.scenario.vehicle.max_agl_m
