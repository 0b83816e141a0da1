#!/usr/bin/env bash
# Per-stage and end-to-end latency of the main job, graphs/radar_slam.toml,
# with the simulated radar paced at its 5 Hz, in threads mode and in
# processes mode, side by side.
#
#   benches/radar_slam_latency.sh            # both modes, 150 frames each (~35 s each)
#   FRAMES=50 MODES=threads benches/radar_slam_latency.sh
#   GRAPH=graphs/radar_slam_replay.toml benches/radar_slam_latency.sh
#       # the same pipeline fed by a recorded sequence at its recorded 5 Hz
#       # (the source is not a simulator sharing the cores); write the
#       # sequence first: radarflow simulate --scene hallway --seed 7 \
#       #   --frames 150 --out target/replay_seq
#
# For each mode it writes a copy of the graph with `rate_hz = 5.0` on the
# `radar` source (and `mode = "processes"` for processes mode) under
# target/radar_slam_latency/, runs the release binary on it with --metrics,
# and prints one table: per stage, `process` p50/p99 and the end-to-end age
# of its outputs (source send -> end of `process`) p50/p99, in ms. The
# graph's own outputs (tables, pictures) land in
# target/radar_slam_latency/out/, not in out/. Synthetic data (the built-in
# simulator).
set -euo pipefail

cd "$(dirname "$0")/.."
FRAMES="${FRAMES:-150}"
RATE_HZ="${RATE_HZ:-5.0}"
MODES="${MODES:-threads processes}"
GRAPH="${GRAPH:-graphs/radar_slam.toml}"
WORK=target/radar_slam_latency
BIN=target/release/radarflow

cargo build --release -p radarflow --quiet
mkdir -p "$WORK/graphs"
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) vCPUs," \
    "AVX-512: $(grep -q avx512f /proc/cpuinfo && echo yes || echo no); load average before: $(cut -d' ' -f1-3 /proc/loadavg)"

for mode in $MODES; do
    graph="$WORK/graphs/$(basename "$GRAPH" .toml)_${mode}.toml"
    # Pace the source; pick the mode. Paths in the graph are relative to its
    # file (../out/radar_slam/...), so outputs go to $WORK/out/.
    python3 - "$graph" "$mode" "$RATE_HZ" "$GRAPH" <<'EOF'
import re, sys
out, mode, rate, src = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
g = open(src).read()
g, n = re.subn(r'(?m)^mode = "threads"$', f'mode = "{mode}"', g)
assert n == 1, "the graph's [runtime] mode line moved"
if re.search(r'(?m)^id = "radar"\nplugin = "sim"\n', g):
    g, n = re.subn(r'(?m)^(id = "radar"\nplugin = "sim"\n)', rf'\1rate_hz = {rate}\n', g)
    assert n == 1, "the graph's radar source moved"
else:
    # A recorded source paces itself (rate = "recorded"); paths stay relative to the repository.
    assert re.search(r'rate = "recorded"', g), "the graph's radar source is neither sim nor recorded"
    g = g.replace('"../target/', '"../../../target/')
open(out, "w").write(g)
EOF
    echo "run: $mode, $FRAMES frames at $RATE_HZ Hz ..." >&2
    start=$SECONDS
    "$BIN" run "$graph" --no-progress --metrics "$WORK/metrics_${mode}.json" \
        --set "radar.frames=$FRAMES" >"$WORK/log_${mode}.txt" 2>&1 || {
        echo "the $mode run failed; its log: $WORK/log_${mode}.txt" >&2
        tail -20 "$WORK/log_${mode}.txt" >&2
        exit 1
    }
    echo "  done in $((SECONDS - start)) s; load average now: $(cut -d' ' -f1-3 /proc/loadavg)" >&2
done

python3 - "$WORK" $MODES <<'EOF'
import json, sys
work, modes = sys.argv[1], sys.argv[2:]
runs = {m: json.load(open(f"{work}/metrics_{m}.json")) for m in modes}
ms = lambda us: us / 1000.0
first = runs[modes[0]]
print()
for m in modes:
    r = runs[m]
    src = next(n for n in r["nodes"] if n["id"] == "radar")
    dropped = sum(e["dropped_full"] + e["dropped_unmatched"] for e in r["edges"])
    blocked = max((e["blocked_ms"] for e in r["edges"] if e["from"].startswith("radar/")), default=0.0)
    print(f"{m}: wall {r['wall_s']:.1f} s, radar fired {src['fired']} at {src['throughput_hz']:.2f} Hz, "
          f"dropped {dropped}, source blocked up to {blocked:.0f} ms on one edge")
print()
head = "| stage | plugin |" + "".join(
    f" {m} process p50 / p99 ms | {m} e2e age p50 / p99 ms |" for m in modes)
print(head)
print("|---|---|" + "---|---|" * len(modes))
for n in first["nodes"]:
    row = f"| {n['id']} | {n['plugin']} |"
    for m in modes:
        x = next(k for k in runs[m]["nodes"] if k["id"] == n["id"])
        p, a = x["latency"], x.get("completion_age", {"count": 0})
        row += f" {ms(p['p50_us']):.1f} / {ms(p['p99_us']):.1f} |"
        row += (f" {ms(a['p50_us']):.1f} / {ms(a['p99_us']):.1f} |" if a["count"] else " - (source) |")
    print(row)
EOF
