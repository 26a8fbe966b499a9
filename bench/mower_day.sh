#!/usr/bin/env bash
# Benchmark (not a test): the mower's day over simulated days, its
# dockings, and power cuts. Part 1 runs `tankerino sim --days 2` on the
# zoned allotment (../shared/maps/zoned/allotment_14x10.geojson: about
# 100 m2 of lawn) starting docked on Monday 08:50 with a 15 Wh pack (a
# seventh of what the lawn takes), a 09:00-19:00 window every day, rain in
# the first window and in the second with 20 dry minutes asked for: the
# release build, ideal noise with the exact odometry (the day's logic on
# its own) beside realistic noise with the MCL localizer, --speed 60 (at
# 120 the link's heartbeats fall behind the dead-man switch thousands of
# times). It prints the run's `day` figures and each day's from
# report.json. Part 2
# is the docking benchmark (example docking-bench): 100 ways home from
# random places of each garden, realistic noise, seeds 1-3. Part 3 cuts
# the power twice while mowing (`--kill power@15s,power@35s`, wall clock,
# --speed 40) on two gardens, realistic noise, seeds 1-3, beside the same
# missions without cuts, and prints where each cut left the mission, where
# it went on, and the lowest zone's coverage with and without the cuts.
#
#   bench/mower_day.sh [--days-only | --docking-only | --power-only]
set -euo pipefail
cd "$(dirname "$0")/.."
part=${1:-all}
root=$(mktemp -d /tmp/tankerino-day.XXXXXX)
trap 'rm -rf "$root"' EXIT
if [ "$part" = all ] || [ "$part" = --days-only ]; then
    cargo build --release --bin tankerino >/dev/null 2>&1
    garden=../shared/maps/zoned/allotment_14x10.geojson
    for setup in "ideal odometry" "realistic mcl"; do
        set -- $setup
        dir="$root/$1"
        start=$(date +%s)
        target/release/tankerino sim --instance "day$$$1" --data-dir "$dir" --report-dir "$dir" \
            --listen 127.0.0.1:0 --map "$garden" --noise "$1" --localizer "$2" --speed 60 \
            --days 2 --start-at "mon 08:50" --schedule "mon-sun 09:00-19:00" --battery-wh 15 \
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
        "charging_s", "returning_s", "resumes", "double_mowed_m2", "mowing_outside_window_s",
        "rain_home_s", "rain_way_home_s", "rain_dry_wait_s_min"]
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
if [ "$part" = all ] || [ "$part" = --docking-only ]; then
    cargo build --release --example docking-bench >/dev/null 2>&1
    target/release/examples/docking-bench --trials 100 --seeds 1,2,3 \
        tests/gardens/two_lawns.geojson ../shared/maps/zoned/allotment_14x10.geojson \
        ../shared/maps/zoned/front_back_16x20.geojson
fi
if [ "$part" = all ] || [ "$part" = --power-only ]; then
    cargo build --release --bin tankerino >/dev/null 2>&1
    echo "## power cuts: --kill power@15s,power@35s beside the same mission without, realistic noise, MCL, --speed 40"
    echo "| garden | seed | cut at s | zone before / after | waypoints before / after | back after s | cut again m2 | lowest zone % with cuts / without | lost | executed twice |"
    echo "|---|---:|---:|---|---|---:|---:|---|---:|---:|"
    for garden in tests/gardens/two_lawns.geojson ../shared/maps/zoned/allotment_14x10.geojson; do
        for seed in 1 2 3; do
            name=$(basename "$garden" .geojson)
            for run in calm cut; do
                kill=()
                [ "$run" = cut ] && kill=(--kill power@15s,power@35s)
                dir="$root/power-$name-$seed-$run"
                target/release/tankerino sim --instance "pc$$$seed$run" --data-dir "$dir" --report-dir "$dir" \
                    --listen 127.0.0.1:0 --map "$garden" --noise realistic --seed "$seed" --speed 40 \
                    "${kill[@]}" --max-sim-minutes 150 --until-done >/dev/null 2>&1 || true
            done
            python3 - "$root/power-$name-$seed-cut/report.json" "$root/power-$name-$seed-calm/report.json" "$name" "$seed" <<'PY'
import json, sys
r, calm = (json.load(open(p)) for p in sys.argv[1:3])
low = lambda r: min((z["coverage_pct"] for z in r.get("zones", [])), default=r["coverage"]["coverage_pct"])
for c in r["supervisor"].get("power_cuts", []):
    get = lambda k: "-" if c.get(k) is None else c[k]
    print(f"| {sys.argv[3]} | {sys.argv[4]} | {c['sim_s']:.0f} | {c['zone_before']} / {get('zone_after')} "
          f"| {c['waypoints_done_before']} / {get('waypoints_done_after')} | {get('resumed_after_s')} "
          f"| {c['double_mowed_m2']:.3f} | {low(r):.2f} / {low(calm):.2f} | {r['link']['lost']} "
          f"| {r['link']['executed_twice']} |")
PY
        done
    done
fi
