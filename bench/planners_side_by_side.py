#!/usr/bin/env python3
"""Side by side: our paths and the CaSSAndRA planner's, scored alike.

    planners_side_by_side.py PATHS_DIR GARDENS_DIR [--cut 0.25]

For every vector garden GARDENS_DIR/NAME.json, scores PATHS_DIR/NAME_swath-polygons.csv
(the swath planner on the polygons), PATHS_DIR/NAME_swath.csv, NAME_grid.csv and
NAME_estar.csv (on the 10 cm raster) with ../shared/bench/coverage_eval.py, and
the peer (CaSSAndRA, best of 12 angles), and prints one Markdown table and
whether the targets hold: for swath, coverage at least the peer's, length at
most, turns at most, no violation; for grid and estar, at least 99 % coverage
and no violation.
"""
import json, os, sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "shared", "bench"))
import coverage_eval as ce  # noqa: E402


def main():
    paths, gardens = sys.argv[1], sys.argv[2]
    cut = float(sys.argv[sys.argv.index("--cut") + 1]) if "--cut" in sys.argv else 0.25
    rows, ok_all, thesis_ok = [], True, True
    for f in sorted(os.listdir(gardens)):
        if not f.endswith(".json"):
            continue
        name = f[:-5]
        gd = json.load(open(os.path.join(gardens, f)))
        peer = ce.best_peer(gd, cut)
        for kind, suffix in (("swath, polygons", "_swath-polygons"), ("swath, raster", "_swath"),
                             ("grid, raster", "_grid"), ("estar, raster", "_estar")):
            csv = os.path.join(paths, name + suffix + ".csv")
            if not os.path.exists(csv):
                continue
            ms_file = os.path.join(paths, name + suffix + ".ms")
            ms = float(open(ms_file).read()) if os.path.exists(ms_file) else None
            ours = ce.score(gd, ce.read_csv(csv), cut, ms)
            if kind.startswith("swath"):
                met = (ours["coverage_pct"] >= peer["coverage_pct"] and ours["length_m"] <= peer["length_m"]
                       and ours["turns"] <= peer["turns"] and ours["violation_m"] == 0)
            else:
                # The thesis planners' target: at least 99 % coverage, no violation.
                met = ours["coverage_pct"] >= 99.0 and ours["violation_m"] == 0
                thesis_ok &= met
            if kind.endswith("polygons"):
                ok_all &= met
            rows.append((name, kind, ours, peer, met))
    print("| garden | ours | coverage % (peer) | length m (peer) | x lower bound (peer) | turns (peer) | violation m (peer) | targets |")
    print("|---|---|---|---|---|---|---|---|")
    for name, kind, o, p, met in rows:
        lb = o["lower_bound_m"]
        print(f"| {name} | {kind} | {o['coverage_pct']:.3f} ({p['coverage_pct']:.3f}) | {o['length_m']:.1f} ({p['length_m']:.1f}) "
              f"| {o['length_m'] / lb:.3f} ({p['length_m'] / lb:.3f}) | {o['turns']} ({p['turns']}) "
              f"| {o['violation_m']:.3f} ({p['violation_m']:.3f}) | {'met' if met else 'not met'} |")
    print()
    print("default planner on the polygons: " + ("every target met" if ok_all else "SOME TARGET NOT MET"))
    print("grid and estar (at least 99 % coverage, violation 0): "
          + ("every target met" if thesis_ok else "SOME TARGET NOT MET"))
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
