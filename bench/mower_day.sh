#!/usr/bin/env bash
# Benchmark (not a test): the mower's day over simulated days, and its
# dockings. Part 1 runs `tankerino sim --days 2` on the zoned allotment
# (../shared/maps/zoned/allotment_14x10.geojson: about 100 m2 of lawn)
# starting docked on Monday 08:50 with a 15 Wh pack (a seventh of what the
# lawn takes), a 09:00-11:00 window every day, rain in the first window
# and in the second with 20 dry minutes asked for: the release build,
# ideal noise with the exact odometry (the day's logic on its own) beside
# realistic noise with the MCL localizer, --speed 60. It prints the run's
# `day` figures and each day's from report.json. Part 2 is the docking
# benchmark (example docking-bench): 100 ways home from random places of
# each garden, realistic noise, seeds 1-3.
#
#   bench/mower_day.sh [--days-only | --docking-only]
set -euo pipefail
cd "$(dirname "$0")/.."
part=${1:-all}
root=$(mktemp -d /tmp/tankerino-day.XXXXXX)
trap 'rm -rf "$root"' EXIT
if [ "$part" != --docking-only ]; then
    cargo build --release --bin tankerino >/dev/null 2>&1
    garden=../shared/maps/zoned/allotment_14x10.geojson
    for setup in "ideal odometry" "realistic mcl"; do
        set -- $setup
        dir="$root/$1"
        start=$(date +%s)
        target/release/tankerino sim --instance "day$$$1" --data-dir "$dir" --report-dir "$dir" \
            --listen 127.0.0.1:0 --map "$garden" --noise "$1" --localizer "$2" --speed 60 \
            --days 2 --start-at "mon 08:50" --schedule "mon-sun 09:00-11:00" --battery-wh 15 \
            --weather "rain@70m+20m,rain@1540m+30m" --dry-minutes 20 --until-done \
            >/dev/null 2>&1 || true
        python3 - "$dir/report.json" "$1 noise, $2" "$(( $(date +%s) - start ))" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
d, s = r["day"], r["safety"]
print(f"## {sys.argv[2]}: completed {r['completed']}, {r['sim_time_s'] / 3600:.1f} simulated h in {sys.argv[3]} s")
print("zones: " + ", ".join(f"{z['name']} {z['coverage_pct']:.2f} %" for z in r["zones"])
      + f"; no-go {s['no_go_violation_m']:.2f} m, off limits {s['outside_m']:.2f} m, collisions {s['collisions']}")
keys = ["charges", "dockings_tried", "dockings_made", "stranded", "energy_wh", "mowing_s",
        "charging_s", "returning_s", "resumes", "double_mowed_m2", "rain_home_s",
        "rain_way_home_s", "rain_dry_wait_s_min"]
print("| | coverage % | " + " | ".join(keys) + " |")
print("|---|" + "---:|" * (len(keys) + 1))
for name, f in [("run", d)] + [(f"day {i + 1}", x) for i, x in enumerate(r.get("days", []))]:
    cov = f.get("coverage_pct")
    cells = [f"{cov:.2f}" if cov is not None else "-"]
    for k in keys:
        v = f.get(k)
        cells.append("-" if v is None else (f"{v:.1f}" if isinstance(v, float) else str(v)))
    print(f"| {name} | " + " | ".join(cells) + " |")
PY
    done
fi
if [ "$part" != --days-only ]; then
    cargo build --release --example docking-bench >/dev/null 2>&1
    target/release/examples/docking-bench --trials 100 --seeds 1,2,3 \
        tests/gardens/two_lawns.geojson ../shared/maps/zoned/allotment_14x10.geojson \
        ../shared/maps/zoned/front_back_16x20.geojson
fi
