#!/usr/bin/env bash
# Soak test of process isolation: a pipeline in processes mode at 5 Hz for
# SOAK_SECONDS (default 3600; CI: SOAK_SECONDS=120), every node under
# restart = "on-failure", with a `kill -9` of a random child every 20-60 s.
# SOAK_PIPELINE picks the pipeline:
#
#   replay (default): a simulated ColoRadar sequence (`radarflow simulate`,
#     50 frames, synthetic data) replayed without end by the `coloradar`
#     source (`loop = true`, recorded rate: 5 Hz) -> `lidar-depth` labels ->
#     `stats-sink`; kills hit `label` and `stats`;
#   demo: graphs/demo.toml (a 4 MiB radar-sized tensor per frame -> affine
#     -> stats-sink); kills hit `gain` and `stats`.
#
# Then it stops the run with SIGINT and checks:
#
#   - the run drained and exited 130 (interrupted), no node failed;
#   - RSS flat: per node (and the supervisor) the largest RSS of the last
#     quarter of the run is within 25 % + 16 MiB of the largest of the first
#     quarter (a restarted child is sampled as the node it runs);
#     first / last / max per node are printed;
#   - every gap reported: the frames the sink never wrote are the gaps the
#     report counts on its input (a kill of the sink may lose up to 2 frames
#     its receiving thread had taken but it had not written yet);
#   - the sink's file has one line per frame it processed, in order (a
#     restarted sink appends);
#   - nothing left in /dev/shm (iox2_*), /tmp/iceoryx2 or $TMPDIR/radarflow-*.
#
# Exits non-zero when a check fails. The source is not killed by default: a
# restarted source starts again from frame 0 (reported as repeats), which
# the frame accounting above does not model; SOAK_KILL_SOURCE=1 includes it
# and then checks only that its repeats are reported.
#
#   SOAK_SECONDS=120 benches/soak.sh                        # CI
#   benches/soak.sh                                          # an hour, replay
#   SOAK_PIPELINE=demo SOAK_SECONDS=600 benches/soak.sh
#   RADARFLOW=target/debug/radarflow SOAK_SECONDS=60 benches/soak.sh
#
# The supervisor writes each child's pid to RADARFLOW_PID_DIR/<node>.pid
# when that variable is set (README.md, "Process isolation"); the kills and
# the RSS samples use it.
#
# Needs bash, python3 (for the JSON) and a built binary (default
# target/release/radarflow, built if missing).

set -euo pipefail

cd "$(dirname "$0")/.."
SOAK_SECONDS=${SOAK_SECONDS:-3600}
KILL_MIN=${SOAK_KILL_MIN_S:-20}
KILL_MAX=${SOAK_KILL_MAX_S:-60}
SEED=${SOAK_SEED:-$(date +%s)}
RADARFLOW=${RADARFLOW:-target/release/radarflow}
if [[ ! -x $RADARFLOW ]]; then
    cargo build --release -p radarflow
fi
RADARFLOW=$(realpath "$RADARFLOW")
RANDOM=$SEED
echo "soak: ${SOAK_SECONDS} s, a kill every ${KILL_MIN}-${KILL_MAX} s, SOAK_SEED=$SEED"

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/pids" "$work/tmp"
restart='restart = "on-failure"\nmax_restarts = 100000\nrestart_backoff_ms = 100'
case ${SOAK_PIPELINE:-replay} in
replay)
    source_id=replay middle_id=label
    "$RADARFLOW" simulate --scene hallway --seed 7 --frames 50 --out "$work/data" >/dev/null
    cat >"$work/graph.toml" <<TOML
[graph]
name = "soak-replay"
description = "A simulated ColoRadar sequence replayed without end -> LiDAR depth labels -> statistics."

[runtime]
mode = "processes"
log_level = "info"

[[node]]
id = "replay"
plugin = "coloradar"
params = { sequence = "$work/data/hallway_seed7", rate = "recorded", speed = 1.0, loop = true }
$(printf "$restart")

[[node]]
id = "label"
plugin = "lidar-depth"
inputs = { lidar = "replay/lidar", radar = "replay/radar" }
sync = "exact"
params = { empty_depth = 10.0 }
$(printf "$restart")

[[node]]
id = "stats"
plugin = "stats-sink"
inputs = { tensor = "label/depth" }
params = { output = "$work/stats.jsonl" }
$(printf "$restart")
TOML
    ;;
demo)
    source_id=radar middle_id=gain
    # The demo graph, endless, at 5 Hz, in processes mode, every node restarted.
    sed -e 's/^mode = "threads"/mode = "processes"/' \
        -e 's/^rate_hz = 20.0/rate_hz = 5.0/' \
        -e 's/frames = 100,/frames = 0,/' \
        -e "s#\"../out/demo_stats.jsonl\"#\"$work/stats.jsonl\"#" \
        -e "s/^id = \"\\(radar\\|gain\\|stats\\)\"/&\\n$restart/" \
        graphs/demo.toml >"$work/graph.toml"
    grep -q 'mode = "processes"' "$work/graph.toml" && grep -q 'rate_hz = 5.0' "$work/graph.toml" ||
        { echo "soak: graphs/demo.toml changed; update this script" >&2; exit 2; }
    ;;
*)
    echo "soak: SOAK_PIPELINE must be replay or demo" >&2
    exit 2
    ;;
esac
victims=("$middle_id" stats)
[[ ${SOAK_KILL_SOURCE:-0} == 1 ]] && victims+=("$source_id")
echo "soak: pipeline ${SOAK_PIPELINE:-replay}, victims ${victims[*]}"
"$RADARFLOW" check "$work/graph.toml" >/dev/null

RADARFLOW_PID_DIR="$work/pids" TMPDIR="$work/tmp" \
    "$RADARFLOW" run "$work/graph.toml" --no-progress --metrics "$work/metrics.json" \
    2>"$work/stderr.txt" &
parent=$!

rss_kib() { awk '/^VmRSS:/ { print $2 }' "/proc/$1/status" 2>/dev/null || true; }
t0=$(date +%s)
next_kill=$((t0 + KILL_MIN + RANDOM % (KILL_MAX - KILL_MIN + 1)))
kills=()
while (($(date +%s) - t0 < SOAK_SECONDS)); do
    if ! kill -0 "$parent" 2>/dev/null; then
        echo "soak: the run ended by itself" >&2
        cat "$work/stderr.txt" >&2
        exit 1
    fi
    now=$(($(date +%s) - t0))
    r=$(rss_kib "$parent")
    [[ -n $r ]] && echo "$now supervisor $r" >>"$work/rss.txt"
    for f in "$work"/pids/*.pid; do
        [[ -e $f ]] || continue
        node=$(basename "$f" .pid)
        r=$(rss_kib "$(cat "$f")")
        [[ -n $r ]] && echo "$now $node $r" >>"$work/rss.txt"
    done
    if (($(date +%s) >= next_kill)); then
        v=${victims[RANDOM % ${#victims[@]}]}
        if [[ -e $work/pids/$v.pid ]] && kill -9 "$(cat "$work/pids/$v.pid")" 2>/dev/null; then
            echo "soak: ${now} s: kill -9 $v"
            kills+=("$v")
        fi
        next_kill=$(($(date +%s) + KILL_MIN + RANDOM % (KILL_MAX - KILL_MIN + 1)))
    fi
    sleep 1
done
kill -INT "$parent"
set +e
wait "$parent"
rc=$?
set -e

printf '%s\n' "${kills[@]}" >"$work/kills.txt"
failed=0
if ((rc != 130)); then
    echo "FAIL: exit status $rc, want 130 (interrupted, drained)"
    failed=1
fi
leftover_shm=$(ls /dev/shm | grep '^iox2_' || true)
leftover_root=$(find /tmp/iceoryx2 -type f 2>/dev/null || true)
leftover_tmp=$(ls "$work/tmp" || true)
if [[ -n $leftover_shm$leftover_root$leftover_tmp ]]; then
    echo "FAIL: left behind: $leftover_shm $leftover_root $leftover_tmp"
    failed=1
fi

python3 - "$work" "${SOAK_KILL_SOURCE:-0}" "$source_id" <<'EOF' || failed=1
import collections, json, sys
work, kill_source, source = sys.argv[1], sys.argv[2] == "1", sys.argv[3]
ok = True
def fail(msg):
    global ok
    ok = False
    print("FAIL:", msg)

m = json.load(open(f"{work}/metrics.json"))
kills = collections.Counter(l.strip() for l in open(f"{work}/kills.txt") if l.strip())
nodes = {n["id"]: n for n in m["nodes"]}
edges = {e["to"]: e for e in m["edges"]}
print("kills:", dict(kills))
for n in m["nodes"]:
    print(f"  {n['id']:<8} fired {n['fired']:>7}  restarts {n['restarts']:>3}  {n['outcome']}")
if m["failures"]:
    fail(f"failures: {m['failures']}")
for v, k in kills.items():
    if nodes[v]["restarts"] != k:
        fail(f"{v}: killed {k} times, restarted {nodes[v]['restarts']}")

# RSS: first quarter's max against the last quarter's, per node.
rss = collections.defaultdict(list)
for line in open(f"{work}/rss.txt"):
    t, node, kib = line.split()
    rss[node].append((int(t), int(kib)))
print("RSS (MiB)          first     last      max   first-quarter max   last-quarter max")
for node, s in sorted(rss.items()):
    end = max(t for t, _ in s)
    early = [k for t, k in s if t <= end / 4] or [s[0][1]]
    late = [k for t, k in s if t >= 3 * end / 4] or [s[-1][1]]
    mib = lambda k: k / 1024
    print(f"  {node:<14} {mib(s[0][1]):8.1f} {mib(s[-1][1]):8.1f} {mib(max(k for _, k in s)):8.1f}"
          f" {mib(max(early)):18.1f} {mib(max(late)):18.1f}")
    if max(late) > 1.25 * max(early) + 16 * 1024:
        fail(f"{node}: RSS grew from {mib(max(early)):.1f} to {mib(max(late)):.1f} MiB")

# The sink's file: one line per processed frame, in order, every missing
# frame a reported gap.
seqs = [json.loads(l)["sequence"] for l in open(f"{work}/stats.jsonl")]
sink = nodes["stats"]
if not (len(seqs) - kills["stats"] <= sink["fired"] <= len(seqs)):
    fail(f"stats: {len(seqs)} lines, fired {sink['fired']}")
repeats = edges["stats/tensor"].get("sequence_repeats", 0)
print(f"sink: {len(seqs)} lines, gaps reported {edges['stats/tensor']['sequence_gaps']}, repeats {repeats}")
if kill_source:
    if kills[source] and repeats == 0:
        fail("the source restarted but no repeat was reported")
else:
    if any(b <= a for a, b in zip(seqs, seqs[1:])):
        fail("stats: sequences out of order")
    produced = nodes[source]["fired"]
    gaps = edges["stats/tensor"]["sequence_gaps"]
    missing = produced - len(seqs)
    slack = 2 * kills["stats"]
    print(f"frames: source sent {produced}, sink wrote {len(seqs)}, missing {missing}, reported {gaps}")
    if not (missing - slack <= gaps <= missing):
        fail(f"{missing} frames missing, {gaps} reported as gaps")
print("soak: OK" if ok else "soak: FAILED")
sys.exit(0 if ok else 1)
EOF
if ((failed)); then
    echo "--- stderr of the run (tail)"
    tail -40 "$work/stderr.txt"
    exit 1
fi
