#!/usr/bin/env python3
"""Side by side: our paths and the CaSSAndRA planner's, scored alike.

    planners_side_by_side.py PATHS_DIR GARDENS_DIR [--cut 0.25]

For every vector garden GARDENS_DIR/NAME.json, scores PATHS_DIR/NAME_swath-polygons.csv
(the swath planner on the polygons), NAME_grid-polygons.csv and NAME_estar-polygons.csv
(the thesis planners on the garden's conservative raster at a fifth of the cut),
PATHS_DIR/NAME_swath.csv, NAME_grid.csv and NAME_estar.csv (on the 10 cm raster)
with ../shared/bench/coverage_eval.py, beside
the peer (CaSSAndRA, all 12 angles, the best kept by coverage_eval's own rule),
and prints one Markdown table with every target judged and, where one is
missed, by how much:

- swath on the polygons: coverage at least the peer's, length and turns at
  most the peer's, no violation;
- swath on the raster: no violation, coverage within 0.5 points of the peer's
  (which plans on the exact geometry), length at most the peer's;
- grid and estar, from the polygons and from the raster: at least 99 %
  coverage, no violation;
- every planner: compute time (NAME_PLANNER.ms, written by planner_bench, the
  least of its runs) at most the peer's time for its search of 12 angles
  (each angle the least of 3 runs).

Exits 1 when a target of the default planner on the polygons is missed.
"""
import json, math, os, sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "shared", "bench"))
import coverage_eval as ce  # noqa: E402

KINDS = (("swath, polygons", "_swath-polygons"), ("swath, raster", "_swath"),
         ("grid, polygons", "_grid-polygons"), ("grid, raster", "_grid"),
         ("estar, polygons", "_estar-polygons"), ("estar, raster", "_estar"))


REPEAT = 3


def peer_search(gd, cut):
    """The peer's best of 12 angles, chosen as coverage_eval.best_peer does,
    and the time of the whole search (the sum of the 12 plans, each the
    least of REPEAT runs, as planner_bench --repeat times ours), ms."""
    best, total_ms = None, 0.0
    for k in range(12):
        ang = math.pi * k / 12
        runs = [ce.peer_path(gd, cut, ang) for _ in range(REPEAT)]
        path, ms = runs[0][0], min(r[1] for r in runs)
        total_ms += ms
        sc = ce.score(gd, path, cut, round(ms, 2))
        key = (sc["coverage_pct"] - 0.2 * sc["violation_m"], -sc["length_m"])
        if best is None or key > best[0]:
            best = (key, sc)
    return best[1], total_ms


def misses(kind, o, p, peer_ms):
    """What `kind`'s targets miss against the peer, each with the amount."""
    out = []
    if o["violation_m"] > 0:
        out.append(f"violation {o['violation_m']:.3f} m")
    if kind == "swath, polygons":
        if o["coverage_pct"] < p["coverage_pct"]:
            out.append(f"coverage {o['coverage_pct'] - p['coverage_pct']:+.3f} pt")
        if o["length_m"] > p["length_m"]:
            out.append(f"length {o['length_m'] / p['length_m']:.3f} x")
        if o["turns"] > p["turns"]:
            out.append(f"turns {o['turns'] - p['turns']:+d}")
    elif kind == "swath, raster":
        if o["coverage_pct"] < p["coverage_pct"] - 0.5:
            out.append(f"coverage {o['coverage_pct'] - p['coverage_pct'] + 0.5:+.3f} pt past -0.5")
        if o["length_m"] > p["length_m"]:
            out.append(f"length {o['length_m'] / p['length_m']:.3f} x")
    elif o["coverage_pct"] < 99.0:
        out.append(f"coverage {o['coverage_pct'] - 99.0:+.3f} pt to 99")
    if o["compute_ms"] is not None and o["compute_ms"] > peer_ms:
        out.append(f"time {o['compute_ms'] / peer_ms:.2f} x")
    return out


def main():
    paths, gardens = sys.argv[1], sys.argv[2]
    cut = float(sys.argv[sys.argv.index("--cut") + 1]) if "--cut" in sys.argv else 0.25
    rows = []
    for f in sorted(os.listdir(gardens)):
        if not f.endswith(".json"):
            continue
        name = f[:-5]
        gd = json.load(open(os.path.join(gardens, f)))
        peer, peer_ms = peer_search(gd, cut)
        for kind, suffix in KINDS:
            csv = os.path.join(paths, name + suffix + ".csv")
            if not os.path.exists(csv):
                continue
            ms_file = os.path.join(paths, name + suffix + ".ms")
            ms = float(open(ms_file).read()) if os.path.exists(ms_file) else None
            ours = ce.score(gd, ce.read_csv(csv), cut, ms)
            rows.append((name, kind, ours, peer, peer_ms, misses(kind, ours, peer, peer_ms)))
    print("| garden | ours | coverage % (peer) | length m (peer) | x lower bound (peer) | turns (peer) "
          "| violation m (peer) | compute ms (peer, 12 angles) | targets |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, kind, o, p, pms, miss in rows:
        lb = o["lower_bound_m"]
        ms = "-" if o["compute_ms"] is None else f"{o['compute_ms']:.0f}"
        print(f"| {name} | {kind} | {o['coverage_pct']:.3f} ({p['coverage_pct']:.3f}) | {o['length_m']:.1f} ({p['length_m']:.1f}) "
              f"| {o['length_m'] / lb:.3f} ({p['length_m'] / lb:.3f}) | {o['turns']} ({p['turns']}) "
              f"| {o['violation_m']:.3f} ({p['violation_m']:.3f}) | {ms} ({pms:.0f}) "
              f"| {'met' if not miss else 'missed: ' + '; '.join(miss)} |")
    print()
    ok_polygons = True
    for kind, _ in KINDS:
        mine = [r for r in rows if r[1] == kind]
        won = sum(1 for r in mine if not r[5])
        ok_polygons &= kind != "swath, polygons" or won == len(mine)
        print(f"{kind}: every target met on {won} of {len(mine)} gardens")
    return 0 if ok_polygons else 1


if __name__ == "__main__":
    sys.exit(main())
