#!/usr/bin/env bash
# Benchmark (not a test): CPU time of the brain (the supervisor and the five
# services; the simulator, which stands in for the Arduino, excluded) at
# --speed 1 on the built-in garden, idle (--manual: autopilot off, the robot
# standing) and mowing, side by side with a baseline build in the same run.
# CPU is user + system time from /proc/PID/stat over a 30 s window after a
# 10 s warm-up, in % of one core.
#
#   bench/brain_cpu.sh [NEW_BINARY [BASELINE_BINARY]]
#
# Without a baseline binary, the polling build (BASE_REV, default 76c9fbe,
# the last commit whose loops woke on a fixed period) is built in a git
# worktree under target/baseline.
set -euo pipefail
cd "$(dirname "$0")/.."
new=${1:-target/release/tankerino}
base=${2:-}
[ -x "$new" ] || cargo build --release
if [ -z "$base" ]; then
    rev=${BASE_REV:-76c9fbe}
    tree=target/baseline/src
    if [ ! -d "$tree" ]; then
        git worktree add --detach "$tree" "$rev" >/dev/null
    fi
    (cd "$tree" && cargo build --release --target-dir ../build >/dev/null 2>&1)
    base=target/baseline/build/release/tankerino
fi
WARMUP=${WARMUP:-10} WINDOW=${WINDOW:-30} python3 - "$new" "$base" <<'PY'
import os, subprocess, sys, tempfile, time, shutil

WARMUP = float(os.environ["WARMUP"])
WINDOW = float(os.environ["WINDOW"])
TICK = os.sysconf("SC_CLK_TCK")

def cpu_ticks(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])  # utime, stime

def name(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            args = f.read().split(b"\0")
        return args[2].decode() if len(args) > 2 and args[1] == b"service" else "supervisor"
    except OSError:
        return None

def brain(root):
    pids = [root]
    try:
        with open(f"/proc/{root}/task/{root}/children") as f:
            pids += [int(p) for p in f.read().split()]
    except OSError:
        pass
    return {p: name(p) for p in pids if name(p) not in (None, "simulator")}

def measure(binary, label, manual):
    data = tempfile.mkdtemp(prefix="tk-cpu-")
    args = [binary, "sim", "--speed", "1", "--instance", f"cpu{os.getpid()}{label[0]}{int(manual)}",
            "--data-dir", data, "--listen", "127.0.0.1:0", "--until-done"]
    if manual:
        args.append("--manual")
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(WARMUP)
        pids = brain(proc.pid)
        before = {p: cpu_ticks(p) for p in pids}
        time.sleep(WINDOW)
        after = {p: cpu_ticks(p) for p in pids}
        per = {}
        for p, n in pids.items():
            per[n] = per.get(n, 0) + (after[p] - before[p]) / TICK / WINDOW * 100
        return sum(per.values()), per, len(pids)
    finally:
        proc.terminate()
        proc.wait()
        shutil.rmtree(data, ignore_errors=True)

rows = []
for manual in (True, False):
    for label, binary in (("event-driven", sys.argv[1]), ("polling baseline", sys.argv[2])):
        total, per, n = measure(binary, label, manual)
        rows.append((label, "idle" if manual else "mowing", total, per, n))

print("| build | robot | brain CPU % of one core | processes | per process % |")
print("|---|---|---:|---:|---|")
for label, mode, total, per, n in rows:
    detail = ", ".join(f"{k} {v:.2f}" for k, v in sorted(per.items()))
    print(f"| {label} | {mode} | {total:.2f} | {n} | {detail} |")
PY
