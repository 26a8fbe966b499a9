#!/usr/bin/env bash
# The localization benchmark on the real processes (not a timed test).
#
# Runs `tankerino sim --noise realistic --max-sim-minutes 120` on every
# garden in ../shared/maps/gardens, with each seed and each localizer
# (the default estimator and the thesis' `odometry`), one mission after the
# other, and prints a Markdown table from the reports, the simulator's
# ground-truth log lines (first collision, first outside-area cell, first
# pose error over 0.25 m), the localizer's update-time statistics
# (state/localizer-timing.json) and how the mapper kept up with the sensor
# reports (state/mapper-timing.json).
#
#   bench/localization/run.sh [--speed X] [--seeds "1 2 3"] [--minutes M]
#                             [--localizers "mcl odometry"] [--gardens DIR]
#                             [--out DIR] [--bin PATH] [--tables-only]
#
# Needs the release binary (cargo build --release) and jq. Each run gets
# its own iceoryx2 instance and data directory under --out (default
# /tmp/tk-bench-localization); results.jsonl there holds one line per run.
# --tables-only prints the tables of the results.jsonl already in --out.
set -euo pipefail
cd "$(dirname "$0")/../.."

speed=50
seeds="1 2 3"
minutes=120
localizers="mcl odometry"
gardens=../shared/maps/gardens
out=/tmp/tk-bench-localization
bin=target/release/tankerino
tables_only=
while [ $# -gt 0 ]; do
    case "$1" in
        --speed) speed=$2; shift 2 ;;
        --seeds) seeds=$2; shift 2 ;;
        --minutes) minutes=$2; shift 2 ;;
        --localizers) localizers=$2; shift 2 ;;
        --gardens) gardens=$2; shift 2 ;;
        --out) out=$2; shift 2 ;;
        --bin) bin=$2; shift 2 ;;
        --tables-only) tables_only=1; shift ;;
        *) echo "unknown argument $1" >&2; exit 2 ;;
    esac
done
[ -x "$bin" ] || { echo "build the release binary first: cargo build --release" >&2; exit 2; }
command -v jq >/dev/null || { echo "jq is needed" >&2; exit 2; }
mkdir -p "$out"
results="$out/results.jsonl"
if [ -z "$tables_only" ]; then
: > "$results"

# The sim time (minutes) of a ground-truth event in a run's log, or null.
event_min() {
    local line
    line=$(grep -m1 "ground truth: $1" "$2" || true)
    if [ -z "$line" ]; then echo null; return; fi
    echo "$line" | sed -E 's/.*sim_s=([0-9.]+).*/\1/' | awk '{ printf "%.1f", $1 / 60 }'
}

run=0
for map in "$gardens"/*.yaml; do
    garden=$(basename "$map" .yaml)
    for seed in $seeds; do
        for loc in $localizers; do
            name="${garden}-${loc}-${seed}"
            run=$((run + 1))
            dir="$out/$name"
            rm -rf "$dir"
            start=$(date +%s)
            set +e
            "$bin" sim --until-done --instance "tkbl$$-$run" --data-dir "$dir" \
                --listen 127.0.0.1:0 --speed "$speed" --map "$map" --seed "$seed" \
                --noise realistic --max-sim-minutes "$minutes" --localizer "$loc" \
                > "$dir.out" 2> "$dir.err"
            code=$?
            set -e
            wall=$(( $(date +%s) - start ))
            report="$dir/report.json"
            if [ ! -f "$report" ]; then
                echo "$name: no report (exit $code), see $dir.err" >&2
                continue
            fi
            timing="$dir/state/localizer-timing.json"
            [ -f "$timing" ] || echo '{}' > "$timing"
            mapper="$dir/state/mapper-timing.json"
            [ -f "$mapper" ] || echo '{}' > "$mapper"
            jq -c --arg garden "$garden" --arg loc "$loc" --argjson seed "$seed" \
                --argjson fc "$(event_min 'first collision' "$dir.err")" \
                --argjson fo "$(event_min 'first outside-area cell' "$dir.err")" \
                --argjson fe "$(event_min 'first pose error over 0.25 m' "$dir.err")" \
                --argjson wall "$wall" --argjson code "$code" \
                --slurpfile t "$timing" --slurpfile mt "$mapper" '{
                    garden: $garden, localizer: $loc, seed: $seed, exit: $code,
                    completed: .completed, sim_min: (.sim_time_s / 60),
                    coverage_pct: .coverage.coverage_pct,
                    explored_pct: .coverage.explored_pct,
                    collisions: .safety.collisions,
                    outside_area_cells: .safety.outside_area_cells,
                    first_collision_min: $fc, first_outside_min: $fo,
                    first_error_over_25cm_min: $fe,
                    rms_error_m: .localization.rms_error_m,
                    max_error_m: .localization.max_error_m,
                    update_p99_us: ($t[0].wall.p99_us // null),
                    update_cpu_p99_us: ($t[0].cpu.p99_us // null),
                    motion_only: ($t[0].motion_only // null),
                    mapper_reports: ($mt[0].reports // null),
                    mapper_missed: ($mt[0].missed // null),
                    mapper_p99_us: ($mt[0].integrate.p99_us // null),
                    restarts: ([.supervisor.restarts[]] | add // 0),
                    wall_s: $wall }' "$report" | tee -a "$results"
        done
    done
done
fi

echo
echo "| garden | localizer | seed | coverage % | collisions | outside cells | first collision (min) | first outside (min) | first error > 0.25 m (min) | rms (m) | max (m) | update p99 wall / cpu (us) | sim min |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
jq -r '"| \(.garden) | \(.localizer) | \(.seed) | \(.coverage_pct * 10 | round / 10) | \(.collisions) | \(.outside_area_cells) | \(.first_collision_min // "-") | \(.first_outside_min // "-") | \(.first_error_over_25cm_min // "-") | \(.rms_error_m * 1000 | round / 1000) | \(.max_error_m * 1000 | round / 1000) | \(.update_p99_us // "-") / \(.update_cpu_p99_us // "-") | \(.sim_min * 10 | round / 10) |"' "$results"

echo
echo "| localizer | runs | coverage % min | collisions max | outside cells max | first collision or outside, earliest (min) | first error > 0.25 m, earliest (min) | rms max (m) | max error max (m) | update p99 wall / cpu max (us) | mapper: reports missed / received, placing p99 max (us) |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
jq -rs 'group_by(.localizer)[] | {
    l: .[0].localizer, n: length,
    cov: (map(.coverage_pct) | min), col: (map(.collisions) | max),
    out: (map(.outside_area_cells) | max),
    first: (map([.first_collision_min, .first_outside_min] | map(select(. != null)) | min) | map(select(. != null)) | min),
    fe: (map(.first_error_over_25cm_min) | map(select(. != null)) | min),
    rms: (map(.rms_error_m) | max), mx: (map(.max_error_m) | max),
    p99: (map(.update_p99_us // 0) | max), cpu: (map(.update_cpu_p99_us // 0) | max),
    mm: (map(.mapper_missed // 0) | add), mr: (map(.mapper_reports // 0) | add),
    mp: (map(.mapper_p99_us // 0) | max) }
  | "| \(.l) | \(.n) | \(.cov * 10 | round / 10) | \(.col) | \(.out) | \(.first // "never") | \(.fe // "never") | \(.rms * 1000 | round / 1000) | \(.mx * 1000 | round / 1000) | \(.p99) / \(.cpu) | \(.mm) / \(.mr), \(.mp) |"' "$results"
