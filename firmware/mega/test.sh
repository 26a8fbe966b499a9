#!/usr/bin/env bash
# Runs the tests of the ATmega2560 firmware binary in the emulated Mega
# (simavr through the avr-tester crate, firmware/mega/emulator-tests):
# builds the binary with build.sh, installs what the simavr crates need
# when missing (as root), runs the tests on the host's toolchain and
# prints the figures they measured. Exits 0 when they all pass.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"

elf="$("$here/build.sh" | tail -n 1)"
[ -f "$elf" ] || { echo "test.sh: build.sh gave no ELF ($elf)" >&2; exit 1; }

. "$here/packages.sh"
ensure_packages test.sh simavr libelf-dev libzstd-dev zlib1g-dev libclang-dev pkg-config

# The host's toolchain (rustup's), not the AVR build's.
unset RUSTC RUSTDOC RUSTC_BOOTSTRAP
export TANKERINO_MEGA_ELF="$elf"
cd "$here/emulator-tests"
# Not --locked, as in build.sh: the gateway's and the model's crates are
# path dependencies.
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
status=0
nice -n 10 cargo test -- --test-threads=2 --nocapture 2>&1 | tee "$log" >&2 || status=$?

echo "== the Mega in the emulator: $elf" >&2
grep -E '^(ack round trip|deadman|ultrasonic|faults|epoch heard|lift|adc|imu)' "$log" >&2 || true
peak="$(grep -oE 'stack peak [0-9]+' "$log" | awk '{print $3}' | sort -n | tail -n 1)"
statics="$(grep -oE 'static [0-9]+ B' "$log" | head -n 1 | awk '{print $2}')"
if [ -n "$peak" ] && [ -n "$statics" ]; then
    echo "RAM: static $statics B + measured stack peak $peak B = $((statics + peak)) B of 8192 B (budget 6144 B)" >&2
fi
echo "tests passed: $(grep -oE '^test result: [a-z]+\. [0-9]+ passed' "$log" | awk '{s += $4} END {print s + 0}')" >&2
exit "$status"
