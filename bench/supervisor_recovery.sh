#!/usr/bin/env bash
# Benchmark (not a test): time from a service's SIGKILL to its restarted
# successor's first heartbeat, over 60 kills of the five services in turn,
# one every 2.5 s (wall clock, from 5 s on): each service dies every 12.5 s,
# after it has run healthy for the policy's 10 s, so every restart is the
# immediate first one and the figure is the restart itself, not a backoff.
# On ../shared/maps/gardens/forest_rows_7x7.yaml with the ideal robot.
# Prints the report's supervisor section: recoveries, p50, p99, max (ms).
#
#   bench/supervisor_recovery.sh [path/to/tankerino]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-target/release/tankerino}
[ -x "$bin" ] || cargo build --release
dir=$(mktemp -d /tmp/tankerino-recovery.XXXXXX)
services=(planner localizer mapper serial-gateway web-gateway)
kills=$(for i in $(seq 0 59); do
    printf '%s@%dms,' "${services[i % 5]}" $((5000 + 2500 * i))
done)
trap 'rm -rf "$dir"' EXIT
"$bin" sim --instance "bench$$" --data-dir "$dir" --report-dir "$dir" --listen 127.0.0.1:0 \
    --map ../shared/maps/gardens/forest_rows_7x7.yaml \
    --noise ideal --speed 10 --kill "$kills" --max-sim-minutes 60 --until-done >/dev/null 2>&1 || true
python3 - "$dir/report.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))["supervisor"]
print(f"kills {s['kills_injected']}, recoveries {s['recoveries']}: "
      f"p50 {s['recovery_ms_p50']} ms, p99 {s['recovery_ms_p99']} ms, max {s['recovery_ms_max']} ms")
print("restarts:", ", ".join(f"{k} {v}" for k, v in s["restarts"].items()))
PY
