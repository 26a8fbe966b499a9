#!/usr/bin/env bash
# Benchmark (not a test): how fast a mission goes, with the queued
# executor (a lane's next step follows the running one on the board without
# stopping) side by side with the one-move-at-a-time executor (the thesis')
# in the same run. For each garden, a calm line and a faulty one (drop 0.25,
# corrupt 0.03, dup 0.1, reorder 0.1 both ways), ideal noise (NOISE=realistic
# for the other), release build, --speed 20, at most 120 simulated minutes.
# The link's timing is the measured one (TIMING=fixed for the 150 ms / 100 ms
# baseline). Prints one line per mission from report.json.
#
#   bench/throughput.sh [GARDEN ...]    (names in ../shared/maps/gardens;
#                                        default: the five public gardens)
#   LINES="calm"                        (the lines to run; default: calm faulty)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/tankerino
[ -x "$bin" ] || cargo build --release
gardens=("$@")
[ ${#gardens[@]} -gt 0 ] || gardens=(forest_rows_7x7 forest_cols_7x7 geometric_garden_12x16
    bush_and_wall_12x16 backyard_20x12)
faults="drop=0.25,corrupt=0.03,dup=0.1,reorder=0.1"
root=$(mktemp -d /tmp/tankerino-throughput.XXXXXX)
trap 'rm -rf "$root"' EXIT
noise=${NOISE:-ideal}
timing=${TIMING:-measured}
lines=${LINES:-calm faulty}
printf '%-24s %-6s %-8s %8s %7s %6s %6s %7s %6s %6s %6s %5s %5s %5s\n' garden line executor sim_s path_m ratio m2_h cover% trips trip/h retx lost infl twice
for g in "${gardens[@]}"; do
    for line in $lines; do
        for executor in queued one-move; do
            dir="$root/$g-$line-$executor"
            spec=""
            [ "$line" = faulty ] && spec=$faults
            "$bin" sim --instance "tp$$" --data-dir "$dir" --report-dir "$dir" --listen 127.0.0.1:0 \
                --map "../shared/maps/gardens/$g.yaml" --noise "$noise" --speed 20 \
                --max-sim-minutes 120 --until-done --link-timing "$timing" --executor "$executor" \
                ${spec:+--faults "$spec"} >/dev/null 2>&1 || true
            python3 - "$dir/report.json" "$g" "$line" "$executor" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
l, t = r["link"], r["throughput"]
h = r["sim_time_s"] / 3600
print(f"{sys.argv[2]:<24} {sys.argv[3]:<6} {sys.argv[4]:<8} {r['sim_time_s']:8.0f} "
      f"{r['path']['length_m']:7.1f} {t['time_ratio']:6.2f} {t['area_m2_per_h']:6.1f} "
      f"{r['coverage']['coverage_pct']:7.2f} {l['deadman_trips']:6d} {l['deadman_trips'] / h:6.1f} "
      f"{l['retransmits']:6d} {l['lost']:5d} {l.get('in_flight_at_end', 0):5d} {l['executed_twice']:5d}")
PY
        done
    done
done
