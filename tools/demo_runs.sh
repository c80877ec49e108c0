#!/usr/bin/env bash
# Run the real-time scripted demo N times (default 10) on an otherwise idle machine and count the
# runs that succeeded with 0 executor and 0 simulator deadline misses. Perception runs, as by
# default. Usage (from anywhere, after cargo build --release --workspace): tools/demo_runs.sh [N]
set -uo pipefail
cd "$(dirname "$0")/.."
runs="${1:-10}"
ok=0
for i in $(seq 1 "$runs"); do
    out=$(target/release/bdg demo --scripted 2>&1)
    verdict=$(grep -E "^bdg demo: (SUCCESS|FAILURE)" <<<"$out")
    sim=$(grep -oE "[0-9]+ missed deadlines" <<<"$out" | head -1)
    frames=$(grep -oE "camera [0-9]+ frames sent, [0-9]+ skipped" <<<"$out" | head -1)
    cloud=$(grep -oE "perception sees the object: [0-9]+ points" <<<"$out" | head -1)
    echo "run $i: ${verdict:-no verdict} | bdg-sim ${sim:-?} | ${frames:-no frames} | ${cloud:-no cloud}"
    if grep -q "SUCCESS.*, 0 deadline misses" <<<"$verdict" && [ "$sim" = "0 missed deadlines" ]; then
        ok=$((ok + 1))
    fi
done
echo "$ok/$runs runs: SUCCESS with 0 executor and 0 simulator deadline misses"
[ "$ok" -eq "$runs" ]
