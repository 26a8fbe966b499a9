#!/usr/bin/env python3
"""The peer's planning time on the scale garden.

    planners_scale_peer.py GARDEN.json [--cut 0.25]

Times the CaSSAndRA planner core (one angle, 0 degrees: lines along the 300 m
side, as swath chooses) on the garden that `planner_bench scale` wrote.
"""
import json, os, sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "shared", "bench"))
import coverage_eval as ce  # noqa: E402

gd = json.load(open(sys.argv[1]))
cut = float(sys.argv[sys.argv.index("--cut") + 1]) if "--cut" in sys.argv else 0.25
path, ms = ce.peer_path(gd, cut, 0.0)
print(f"scale peer (CaSSAndRA, polygons): plan {ms:.0f} ms, {len(path)} points")
