"""Write docs/figures/scene_jacksboro.png: the 3D view (trajopt.view) of the jacksboro DEM world
with its A* path (seed 0) and the refined trajectory, as headless Chromium renders it.

    python tools/make_scene_figure.py                 # docs/figures/scene_jacksboro.png
    python tools/make_scene_figure.py --scenario simple --out results/simple.png --html results/simple.html

A* is deterministic and the refinement too, so a rerun gives the same scene
(the PNG may differ in a few anti-aliased pixels between Chromium versions).
Needs Chromium (Debian: ``apt-get install -y chromium``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="jacksboro", help="bundled name or TOML path (default jacksboro)")
    ap.add_argument("--planner", default="astar")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None,
                    help="PNG to write (default docs/figures/scene_<scenario>.png)")
    ap.add_argument("--html", type=Path, default=None,
                    help="also keep the HTML scene here (default: results/scene_<scenario>.html)")
    ap.add_argument("--exaggeration", type=float, default=2.0, help="vertical exaggeration (default 2)")
    ap.add_argument("--window", default="1400x900", help="screenshot size WxH (default 1400x900)")
    args = ap.parse_args(argv)

    import acoplan
    from trajopt import Limits, refine
    from trajopt.view import screenshot, write_scene_html

    try:
        w, h = (int(v) for v in args.window.lower().split("x"))
    except ValueError:
        ap.error(f"--window must be WxH, e.g. 1400x900, got {args.window!r}")
    t0 = time.perf_counter()
    sc = acoplan.Scenario.load(args.scenario)
    res = acoplan.plan(sc, args.planner, seed=args.seed)
    if res.path is None or len(res.path) < 2:
        print(f"{args.planner} found no path on {sc.name}: {res.message}", file=sys.stderr)
        return 1
    traj = refine(sc, res.path, limits=Limits.from_scenario(sc))
    print(f"{sc.name}: {args.planner} {res.length_m:.0f} m; refined: {traj.status} ({traj.message})")
    slug = "".join(c if c.isalnum() or c in "-_" else "_" for c in sc.name)
    html = args.html or ROOT / "results" / f"scene_{slug}.html"
    out = args.out or ROOT / "docs" / "figures" / f"scene_{slug}.png"
    title = f"{sc.name}: {args.planner} (seed {args.seed}) and its refined trajectory"
    write_scene_html(html, sc, paths={args.planner: res.path}, trajectory=traj,
                     vertical_exaggeration=args.exaggeration, title=title)
    r = screenshot(html, out, window=(w, h))
    errors = [ln for ln in r.stderr.splitlines() if "Uncaught" in ln]
    for ln in errors:
        print(ln, file=sys.stderr)
    print(f"wrote {html} and {out} in {time.perf_counter() - t0:.1f} s")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
