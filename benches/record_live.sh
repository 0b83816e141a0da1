#!/usr/bin/env bash
# What recording and the live view cost the main pipeline, side by side in
# one run of this script: graphs/radar_slam_replay.toml (the main job's
# stages fed by a recorded ColoRadar-layout sequence at its recorded 5 Hz)
# run three times, as the robot would run it:
#   plain   no recording, no live view;
#   record  --record of every output port (raw and Foxglove channels);
#   live, no viewer   --live with nobody connected;
#   live    --live with one Foxglove client subscribed to every channel
#           (tests/python/foxglove_ws_client.py; pip install websockets).
# For each: end-to-end age p50/p99 of the last stages' outputs (source send
# -> end of `process`), drops on edges, drops by the recorder / live view.
# Then the recorder's write throughput (MB/s of file written while the
# `record` run lasted, and of a run recording only the radar at full speed)
# against `dd` writing the same number of bytes to the same disk.
#
#   radarflow simulate --scene hallway --seed 7 --frames 150 --out target/replay_seq   # once
#   benches/record_live.sh                 # 150 frames per run, ~30 s each
#   FRAMES=50 benches/record_live.sh
# Synthetic data (the built-in simulator's hallway, seed 7).
set -euo pipefail
cd "$(dirname "$0")/.."
FRAMES="${FRAMES:-150}"
WORK=target/record_live
BIN=target/release/radarflow
cargo build --release -p radarflow --quiet
[ -d target/replay_seq/hallway_seed7 ] || "$BIN" simulate --scene hallway --seed 7 --frames 150 --out target/replay_seq >/dev/null
rm -rf "$WORK" && mkdir -p "$WORK/graphs"
sed 's#"\.\./target/#"../../../target/#g' graphs/radar_slam_replay.toml > "$WORK/graphs/replay.toml"
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) vCPUs," \
    "AVX-512: $(grep -q avx512f /proc/cpuinfo && echo yes || echo no); load average before: $(cut -d' ' -f1-3 /proc/loadavg)"

run() { # name, extra args...
    local name=$1; shift
    "$BIN" run "$WORK/graphs/replay.toml" --no-progress --metrics "$WORK/metrics_$name.json" \
        --set "radar.frames=$FRAMES" "$@" >"$WORK/log_$name.txt" 2>&1
}

echo "plain ..." >&2
run plain
echo "record ..." >&2
start=$(date +%s.%N)
run record --record "$WORK/all.mcap"
end=$(date +%s.%N)
echo "$start $end" > "$WORK/record_times"
echo "live, no viewer ..." >&2
run live_idle --live 127.0.0.1:0
echo "live ..." >&2
"$BIN" run "$WORK/graphs/replay.toml" --no-progress --metrics "$WORK/metrics_live.json" \
    --set "radar.frames=$FRAMES" --live 127.0.0.1:0 >"$WORK/log_live.txt" 2>"$WORK/err_live.txt" &
pid=$!
for _ in $(seq 100); do grep -q "live view: ws://" "$WORK/err_live.txt" && break; sleep 0.1; done
port=$(grep -o "ws://127.0.0.1:[0-9]*" "$WORK/err_live.txt" | head -1 | sed 's/.*://')
python3 tests/python/foxglove_ws_client.py "ws://127.0.0.1:$port" --seconds 600 > "$WORK/client_live.json"
wait $pid

# The recorder at full speed: the radar only, the sequence read as fast as it goes.
echo "record, radar only, as fast as possible ..." >&2
cat > "$WORK/graphs/radar_only.toml" <<EOG
[graph]
name = "record-throughput"

[[node]]
id = "radar"
plugin = "coloradar"
params = { sequence = "../../../target/replay_seq/hallway_seed7", calib = "", rate = "fast", frames = 0 }

[[node]]
id = "sink"
plugin = "stats-sink"
inputs = { tensor = "radar/radar" }
params = { output = "../radar.jsonl" }
EOG
start=$(date +%s.%N)
"$BIN" run "$WORK/graphs/radar_only.toml" --no-progress --metrics "$WORK/metrics_fast.json" \
    --record "$WORK/radar.mcap" --record-ports radar/radar >"$WORK/log_fast.txt" 2>&1
end=$(date +%s.%N)
echo "$start $end" > "$WORK/fast_times"
bytes=$(stat -c %s "$WORK/radar.mcap")
dd_start=$(date +%s.%N)
dd if=/dev/zero of="$WORK/dd.bin" bs=1M count=$((bytes / 1048576 + 1)) conv=fdatasync status=none
dd_out=$(python3 -c "import sys; print(float(sys.argv[2]) - float(sys.argv[1]))" "$dd_start" "$(date +%s.%N)")
rm -f "$WORK/dd.bin"

# Reading back: the same 150 frames of radar (and LiDAR, pose, IMU) from
# the heatmap folder (the coloradar reader, as fast as it goes) and from the
# `record` run's file (`radarflow replay --fast`, the reader replaced).
sed -e 's#rate = "fast", frames = 0 }#elevation_bins = [8, 24], rate = "fast", frames = 0 }#' \
    "$WORK/graphs/radar_only.toml" > "$WORK/graphs/read.toml"
echo "read the folder, then replay the recording, as fast as possible ..." >&2
start=$(date +%s.%N)
"$BIN" run "$WORK/graphs/read.toml" --no-progress >"$WORK/log_read_folder.txt" 2>&1
echo "$start $(date +%s.%N)" > "$WORK/read_folder_times"
start=$(date +%s.%N)
"$BIN" replay "$WORK/all.mcap" "$WORK/graphs/read.toml" --replace radar --fast --no-progress >"$WORK/log_read_mcap.txt" 2>&1
echo "$start $(date +%s.%N)" > "$WORK/read_mcap_times"

python3 - "$WORK" "$dd_out" <<'PY'
import json, os, sys
work, dd_s = sys.argv[1], float(sys.argv[2].strip().splitlines()[-1])
ms = lambda us: us / 1000.0
print()
print("| run | e2e p50 (ms) | e2e p99 (ms) | edge drops | tap taken | tap dropped | wall (s) |")
print("|---|---|---|---|---|---|---|")
for name in ("plain", "record", "live_idle", "live"):
    r = json.load(open(f"{work}/metrics_{name}.json"))
    sinks = [n for n in r["nodes"] if n["completion_age"]["count"] > 0]
    p50 = max(ms(n["completion_age"]["p50_us"]) for n in sinks)
    p99 = max(ms(n["completion_age"]["p99_us"]) for n in sinks)
    drops = sum(e["dropped_full"] + e["dropped_unmatched"] for e in r["edges"])
    taken = sum(t["taken"] for t in r.get("recording", []))
    tdrop = sum(t["dropped"] for t in r.get("recording", []))
    label = {"live_idle": "live, no viewer", "live": "live, one viewer"}.get(name, name)
    print(f"| {label} | {p50:.0f} | {p99:.0f} | {drops} | {taken} | {tdrop} | {r['wall_s']:.1f} |")
c = json.load(open(f"{work}/client_live.json"))
print(f"\nlive client received {sum(c['counts'].values())} messages on {len(c['counts'])} channels")
s, e = map(float, open(f"{work}/record_times").read().split())
size = os.path.getsize(f"{work}/all.mcap")
print(f"record run: {size / 1e6:.0f} MB written in {e - s:.1f} s ({size / 1e6 / (e - s):.1f} MB/s, paced by the 5 Hz source)")
s, e = map(float, open(f"{work}/fast_times").read().split())
size = os.path.getsize(f"{work}/radar.mcap")
f = json.load(open(f"{work}/metrics_fast.json"))
tdrop = sum(t["dropped"] for t in f.get("recording", []))
print(f"radar only, as fast as possible: {size / 1e6:.0f} MB in {e - s:.1f} s = {size / 1e6 / (e - s):.0f} MB/s "
      f"(recorder dropped {tdrop}); dd of the same size with fdatasync: {size / 1e6 / dd_s:.0f} MB/s")
for name, what in (("read_folder", "heatmap folder (coloradar, fast)"), ("read_mcap", "recording (replay --fast)")):
    s, e = map(float, open(f"{work}/{name}_times").read().split())
    print(f"{what}: 150 frames in {e - s:.1f} s = {150 / (e - s):.0f} frames/s, "
          f"{30.0 / (e - s):.0f}x the recorded 5 Hz (whole process, start-up included)")
PY
