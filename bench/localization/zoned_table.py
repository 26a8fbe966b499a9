#!/usr/bin/env python3
"""Tables of the open-edge benchmark (bench/localization/zoned.sh).

Reads the runs' JSON lines (the localization benchmark's `--json` output
with the row's name added) and prints, in Markdown:

- every run;
- per garden and row, the worst of its seeds;
- the targets judged per garden on the target row (`mcl+camera`, the
  thesis hardware without GNSS): 0 m over no-go areas, 0 m off limits,
  0 collisions, pose error RMS under 0.10 m and maximum under 0.25 m, the
  2-sigma ellipse holding the true position at least 95 % of the time,
  at least 95 % of every zone cut; by how much each missed target misses.

    zoned_table.py RESULTS.jsonl [--target-row mcl+camera]
"""

import json
import sys

ROWS = ["odometry", "mcl", "mcl+camera-unguarded", "mcl+camera", "mcl+gnss", "mcl+camera+gnss"]


def load(path):
    runs = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line.startswith("{"):
                runs.append(json.loads(line))
    return runs


def zone_min(run):
    zones = run.get("zones") or {}
    return min(zones.values()) if zones else float("nan")


def worst(runs):
    return {
        "zone_min": min(zone_min(r) for r in runs),
        "no_go": max(r["no_go_m"] for r in runs),
        "off": max(r["off_limits_m"] for r in runs),
        "col": max(r["collisions"] for r in runs),
        "rms": max(r["rms_error_m"] for r in runs),
        "max": max(r["max_error_m"] for r in runs),
        "in2s": min(r["inside_2sigma_pct"] for r in runs),
        "done": sum(1 for r in runs if r["completed"]),
        "n": len(runs),
    }


def order(row):
    return ROWS.index(row) if row in ROWS else len(ROWS)


def main():
    args = sys.argv[1:]
    target = "mcl+camera"
    if "--target-row" in args:
        i = args.index("--target-row")
        target = args[i + 1]
        del args[i : i + 2]
    if len(args) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    runs = load(args[0])
    if not runs:
        print("no runs in " + args[0], file=sys.stderr)
        return 1
    gardens = sorted({r["map"] for r in runs})

    print("| garden | row | seed | done (min) | zones' coverage % | no-go m | off limits m | collisions | rms m | max m | inside 2 sigma % | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in sorted(runs, key=lambda r: (r["map"], order(r["row"]), r["seed"])):
        zones = " / ".join(f"{v:.1f}" for v in (r.get("zones") or {}).values())
        done = f"{r['sim_min']:.0f}" if r["completed"] else "not done"
        print(
            f"| {r['map']} | {r['row']} | {r['seed']} | {done} | {zones} | {r['no_go_m']:.2f} | "
            f"{r['off_limits_m']:.2f} | {r['collisions']} | {r['rms_error_m']:.3f} | {r['max_error_m']:.3f} | "
            f"{r['inside_2sigma_pct']:.1f} | {r['wall_s']:.0f} |"
        )

    print()
    print("Worst of the seeds:")
    print()
    print("| garden | row | runs done | zone coverage % min | no-go m max | off limits m max | collisions max | rms m max | max m max | inside 2 sigma % min |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for g in gardens:
        for row in sorted({r["row"] for r in runs if r["map"] == g}, key=order):
            w = worst([r for r in runs if r["map"] == g and r["row"] == row])
            print(
                f"| {g} | {row} | {w['done']} / {w['n']} | {w['zone_min']:.1f} | {w['no_go']:.2f} | {w['off']:.2f} | "
                f"{w['col']} | {w['rms']:.3f} | {w['max']:.3f} | {w['in2s']:.1f} |"
            )

    print()
    print(f"Targets on `{target}`, worst of the seeds (met, or missed by how much):")
    print()
    print("| garden | no-go 0 m | off limits 0 m | collisions 0 | rms < 0.10 m | max < 0.25 m | 2 sigma >= 95 % | every zone >= 95 % |")
    print("|---|---|---|---|---|---|---|---|")
    for g in gardens:
        sel = [r for r in runs if r["map"] == g and r["row"] == target]
        if not sel:
            continue
        w = worst(sel)

        def judge(ok, miss):
            return "met" if ok else "missed: " + miss

        print(
            "| "
            + " | ".join(
                [
                    g,
                    judge(w["no_go"] == 0, f"{w['no_go']:.2f} m"),
                    judge(w["off"] == 0, f"{w['off']:.2f} m"),
                    judge(w["col"] == 0, f"{w['col']}"),
                    judge(w["rms"] < 0.10, f"{w['rms']:.3f} m (+{w['rms'] - 0.10:.3f})"),
                    judge(w["max"] < 0.25, f"{w['max']:.3f} m (+{w['max'] - 0.25:.3f})"),
                    judge(w["in2s"] >= 95, f"{w['in2s']:.1f} % ({w['in2s'] - 95:.1f} pt)"),
                    judge(w["zone_min"] >= 95, f"{w['zone_min']:.1f} % ({w['zone_min'] - 95:.1f} pt)"),
                ]
            )
            + " |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
