"""Shared fixtures: small scenarios built in code, and the test data folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from acoplan import Scenario

DATA = Path(__file__).parent / "data"


def small_dict(**over):
    """A 2 km x 2 km x 600 m world with 100 m cells: 21 x 21 x 7 nodes."""
    d = {
        "name": "small-test",
        "world": {"size_m": [2000.0, 2000.0, 600.0], "cell_m": 100.0},
        "terrain": {
            "base_m": 0.0,
            "peaks": [
                {"x_m": 1000.0, "y_m": 1000.0, "h_m": 500.0, "sx_m": 350.0, "sy_m": 350.0},
                {"x_m": 500.0, "y_m": 1500.0, "h_m": 300.0, "sx_m": 300.0, "sy_m": 250.0},
                {"x_m": 1500.0, "y_m": 500.0, "h_m": 350.0, "sx_m": 250.0, "sy_m": 300.0},
            ],
        },
        "mission": {"start_m": [100.0, 100.0, 100.0], "goal_m": [1900.0, 1900.0, 120.0], "clearance_m": 30.0},
        "vehicle": {"v_max_mps": 20.0, "a_max_mps2": 4.0, "min_turn_radius_m": 200.0},
    }
    for k, v in over.items():
        sec, _, key = k.partition("__")
        if key:
            d[sec][key] = v
        else:
            d[sec] = v
    return d


@pytest.fixture(scope="session")
def small():
    return Scenario.from_dict(small_dict(), source="small-test")


def dense_clearance_ok(scenario, path, spacing=5.0, slack=1e-6):
    """Independent check: every point of the polyline, sampled every `spacing` m,
    is at least the clearance above the analytic terrain (vertical gap, which
    upper-bounds Euclidean distance), and a brute-force Euclidean check on the
    closest samples."""
    p = np.asarray(path, dtype=float)
    pts = [p[:1]]
    for a, b in zip(p[:-1], p[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        t = np.linspace(0, 1, n + 1)[1:, None]
        pts.append(a + t * (b - a))
    pts = np.vstack(pts)
    t = scenario.terrain
    gap = pts[:, 2] - t.height(pts[:, 0], pts[:, 1])
    if (gap < scenario.clearance_m - slack).any():
        return False
    # brute force Euclidean distance for the 20 lowest points: a fine local surface patch
    c = scenario.clearance_m
    for q in pts[np.argsort(gap)[:20]]:
        u = np.linspace(q[0] - c, q[0] + c, 81)
        v = np.linspace(q[1] - c, q[1] + c, 81)
        U, V = np.meshgrid(u, v, indexing="ij")
        H = t.height(U, V)
        d = np.sqrt((U - q[0]) ** 2 + (V - q[1]) ** 2 + (H - q[2]) ** 2).min()
        if d < c - 0.5:  # the patch is sampled at c/40: allow that resolution
            return False
    return True
