#!/usr/bin/env bash
# The planner benchmark: every planner on every map, the side-by-side with
# the CaSSAndRA planner on the vector gardens (the shared ones and three of
# the benchmark's own, bench/gardens), the 300 m x 200 m lawn, and the
# repair after a new obstacle. Measures; does not judge (no thresholds),
# except that it says which targets the side-by-side meets.
#
#   bench/planners.sh [OUT_DIR]        (default: target/bench-planners)
#
# Needs ../shared beside this repository, Python 3 with venv, and network
# access the first time (pip install of bench/requirements.txt into
# $BENCH_VENV, default /tmp/venv-bench).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-target/bench-planners}"
SHARED="../shared"
VENV="${BENCH_VENV:-/tmp/venv-bench}"
mkdir -p "$OUT/paths"
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install -q -r bench/requirements.txt
fi
cargo build --release -q -p tankerino-coverage --example planner_bench
BIN="${CARGO_TARGET_DIR:-target}/release/examples/planner_bench"

echo "## Every planner on every map (cut 0.25 m)"
echo
# The gardens' times are the least of 3 runs (the side-by-side times the
# peer alike); the buildings' plans take seconds and run once.
{
    "$BIN" table --maps "$SHARED/maps/gardens" --out "$OUT/paths" --repeat 3
    "$BIN" table --maps "$SHARED/maps/ipa" --out "$OUT/paths" | tail -n +3
} | tee "$OUT/table.md"
echo
echo "## Side by side with the CaSSAndRA planner (coverage_eval.py, cut 0.25 m)"
echo
"$VENV/bin/python" bench/planners_side_by_side.py "$OUT/paths" "$SHARED/maps/gardens" | tee "$OUT/side_by_side.md" || true
echo
echo "## Gardens of the same kinds, not shared (bench/gardens/make_gardens.py)"
echo
"$VENV/bin/python" bench/gardens/make_gardens.py "$OUT/own"
"$BIN" table --maps "$OUT/own" --out "$OUT/own/paths" --repeat 3 | tee "$OUT/own_table.md"
echo
"$VENV/bin/python" bench/planners_side_by_side.py "$OUT/own/paths" "$OUT/own" | tee "$OUT/own_side_by_side.md" || true
echo
echo "## 300 m x 200 m lawn, 60 trees, 10 cm cells"
echo
for p in swath grid estar; do "$BIN" scale --out "$OUT" --planner "$p"; done | tee "$OUT/scale.md"
"$BIN" scale --out "$OUT" --planner swath --polygons | tee -a "$OUT/scale.md"
"$VENV/bin/python" bench/planners_scale_peer.py "$OUT/scale_300x200.json" | tee -a "$OUT/scale.md"
# The park's targets: swath (raster and polygons) within the peer's time for
# one angle, every planner under 1 GB.
awk '
    /^scale peer/ { for (i = 1; i <= NF; i++) if ($i == "plan") peer = $(i + 1) }
    /^scale [a-z]+ \(/ && $2 != "peer" {
        for (i = 1; i <= NF; i++) {
            if ($i == "plan") ms[NR] = $(i + 1)
            if ($i == "memory") mb[NR] = $(i + 1)
        }
        what[NR] = $2 (($3 ~ /polygons/) ? ", polygons" : ", raster")
    }
    END {
        for (n in what) {
            verdict = (mb[n] < 1024) ? "memory met" : "memory missed"
            if (what[n] ~ /^swath/)
                verdict = verdict "; time " sprintf("%.2f", ms[n] / peer) " x the peer'"'"'s one angle, " ((ms[n] <= peer) ? "met" : "missed")
            print "park target, " what[n] ": " verdict
        }
    }' "$OUT/scale.md" | sort | tee -a "$OUT/scale.md"
echo
echo "## Repair after a new obstacle"
echo
"$BIN" repair --map "$SHARED/maps/gardens/bush_and_wall_12x16.yaml" | tee "$OUT/repair.md"
awk -F'|' '/^\| (swath|grid|estar) / { printf "repair target (under 20 ms), %s: %s\n", $2, ($3 + 0 < 20 ? "met" : "missed") }' "$OUT/repair.md" \
    | sed 's/,  */, /; s/ :/:/' | tee -a "$OUT/repair.md"
