#!/usr/bin/env bash
# The open-edge benchmark: two hours of simulated mowing with realistic
# noise on owner's gardens (GeoJSON, most edges open), seeds 1-3, in one
# process per run (example `localization-bench`, the same cores as the
# services), side by side:
#
#   odometry      the thesis: dead reckoning
#   mcl           the particle filter on the range sensors alone
#   mcl+camera    the thesis hardware: the camera's lawn edges weighed
#                 against the zones' outlines (the target row)
#   mcl+camera+gnss  with an RTK receiver fitted besides
#
# and, asked for by name, mcl+camera-unguarded: the target row without the
# safety rule (which runs on every garden), to measure what the rule does.
#
# and the targets judged per garden (bench/localization/zoned_table.py).
#
#   bench/localization/zoned.sh [--seeds "1 2 3"] [--minutes 120]
#       [--rows "odometry mcl mcl+camera mcl+camera+gnss"] [--jobs 2]
#       [--out DIR] [--tables-only] GARDEN.geojson...
#
# Without gardens: ../shared/maps/zoned/*.geojson and the gardens of the
# same form kept here (bench/gardens/zoned/). Results: DIR/results.jsonl
# (default /tmp/tk-bench-zoned), one JSON line per run.
set -euo pipefail
cd "$(dirname "$0")/../.."

seeds="1 2 3"
minutes=120
rows="odometry mcl mcl+camera mcl+camera+gnss"
jobs=2
out=/tmp/tk-bench-zoned
tables_only=
gardens=()
while [ $# -gt 0 ]; do
    case "$1" in
        --seeds) seeds=$2; shift 2 ;;
        --minutes) minutes=$2; shift 2 ;;
        --rows) rows=$2; shift 2 ;;
        --jobs) jobs=$2; shift 2 ;;
        --out) out=$2; shift 2 ;;
        --tables-only) tables_only=1; shift ;;
        -*) echo "unknown argument $1" >&2; exit 2 ;;
        *) gardens+=("$1"); shift ;;
    esac
done
[ ${#gardens[@]} -gt 0 ] || gardens=(../shared/maps/zoned/*.geojson bench/gardens/zoned/*.geojson)
bench=target/release/examples/localization-bench
mkdir -p "$out"
results="$out/results.jsonl"
if [ -z "$tables_only" ]; then
    cargo build --release --example localization-bench >&2
    : > "$results"
    list="$out/runs.txt"
    : > "$list"
    for g in "${gardens[@]}"; do
        for seed in $seeds; do
            for row in $rows; do
                echo "$row $seed $g" >> "$list"
            done
        done
    done
    # One run: its row's flags, its JSON line with the row's name added.
    run_one() {
        local row=$1 seed=$2 garden=$3 flags=()
        case "$row" in
            odometry) flags=(--localizer odometry) ;;
            mcl) flags=() ;;
            mcl+camera) flags=(--camera) ;;
            mcl+camera-unguarded) flags=(--camera --no-guard) ;;
            mcl+gnss) flags=(--gnss) ;;
            mcl+camera+gnss) flags=(--camera --gnss) ;;
            *) echo "unknown row $row" >&2; return 2 ;;
        esac
        "$bench" --json --seeds "$seed" --minutes "$minutes" "${flags[@]}" "$garden" \
            | sed "s/^{/{\"row\":\"$row\",/"
    }
    export -f run_one
    export bench minutes
    xargs -P "$jobs" -L 1 bash -c 'run_one "$@"' _ < "$list" | tee -a "$results" >&2
fi
python3 bench/localization/zoned_table.py "$results"
