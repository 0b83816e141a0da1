#!/usr/bin/env bash
# Runs radarflow's fuzz targets (cargo-fuzz, nightly toolchain).
#
#   fuzz/run.sh TARGET LIMIT   one target
#   fuzz/run.sh all LIMIT      every target in turn (the CI smoke: a crash in
#                              any of them makes the script exit 1)
#   fuzz/run.sh list           the targets
#
# LIMIT: `60` or `60s` runs for that many seconds; `100000r` runs that many
# executions. Extra arguments after LIMIT go to libFuzzer (e.g. -seed=1).
#
# Every run: one process (libFuzzer's default, no -jobs/-fork), debug
# assertions and overflow checks on (-a), AddressSanitizer, at most 2 GiB of
# RSS and 2 GiB in one allocation (a reader that tries more is a finding, as
# the issue's ".bt that allocates 6 GiB" is), 10 s per input (a hang is a
# finding). The committed seeds are fuzz/corpus/TARGET/; what libFuzzer
# learns goes to fuzz/work-corpus/TARGET/ and crash reproducers to
# fuzz/artifacts/TARGET/ (neither is committed). Per-input scratch files go
# to a fresh folder under /dev/shm, removed at exit.
#
# Environment: FUZZ_TOOLCHAIN (default nightly), FUZZ_SANITIZER (default
# address; `none` runs about twice as fast), FUZZ_RSS_MB (default 2048).
set -euo pipefail
cd "$(dirname "$0")"

toolchain=${FUZZ_TOOLCHAIN:-nightly}
sanitizer=${FUZZ_SANITIZER:-address}
rss_mb=${FUZZ_RSS_MB:-2048}
cargo_fuzz=(cargo "+$toolchain" fuzz)

targets() { "${cargo_fuzz[@]}" list; }

usage() {
    sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'
    exit 2
}

[ $# -ge 1 ] || usage
what=$1
shift
if [ "$what" = list ]; then
    targets
    exit 0
fi
[ $# -ge 1 ] || usage
limit=$1
shift
case "$limit" in
    *r) limit_flag="-runs=${limit%r}" ;;
    *s) limit_flag="-max_total_time=${limit%s}" ;;
    *) limit_flag="-max_total_time=$limit" ;;
esac
[[ "${limit_flag#*=}" =~ ^[0-9]+$ ]] || usage

# The graph target must not load shared libraries named by the environment.
unset RADARFLOW_PLUGIN_PATH
scratch_base=/dev/shm
[ -d "$scratch_base" ] && [ -w "$scratch_base" ] || scratch_base=${TMPDIR:-/tmp}
RADARFLOW_FUZZ_TMP=$(mktemp -d "$scratch_base/radarflow-fuzz.XXXXXX")
export RADARFLOW_FUZZ_TMP
trap 'rm -rf "$RADARFLOW_FUZZ_TMP"' EXIT

build_flags=(-a -s "$sanitizer")
# `weights` (and the learned-depth plugins in `graph`'s registry) need candle:
# FUZZ_FEATURES=weights builds them; `all` runs the targets the build has.
[ -n "${FUZZ_FEATURES:-}" ] && build_flags+=(--features "$FUZZ_FEATURES")
[ "$what" = weights ] && [ -z "${FUZZ_FEATURES:-}" ] && build_flags+=(--features weights)

run_one() {
    local t=$1
    shift
    mkdir -p "work-corpus/$t" "artifacts/$t"
    local log="$RADARFLOW_FUZZ_TMP/$t.log"
    local rc=0
    "${cargo_fuzz[@]}" run "${build_flags[@]}" "$t" "work-corpus/$t" "corpus/$t" -- \
        "$limit_flag" -rss_limit_mb="$rss_mb" -malloc_limit_mb="$rss_mb" -timeout=10 \
        -artifact_prefix="artifacts/$t/" -print_final_stats=1 "$@" 2>"$log" || rc=$?
    # libFuzzer's final statistics: executions and their rate.
    local runs rate
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
    rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
    if [ "$rc" -ne 0 ]; then
        echo "fuzz $t: FAILED (rc $rc) after ${runs:-?} executions; libFuzzer's report:" >&2
        grep -v '^#[0-9]' "$log" | tail -60 >&2
        ls -1 "artifacts/$t" >&2 || true
        return 1
    fi
    printf 'fuzz %-12s ok: %s executions, %s exec/s\n' "$t" "${runs:-?}" "${rate:-?}"
}

if [ "$what" = all ]; then
    # Build every target once (the main cost), then run each in turn.
    "${cargo_fuzz[@]}" build "${build_flags[@]}"
    failed=()
    for t in $(targets); do
        if [ "$t" = weights ] && [[ " ${build_flags[*]} " != *" weights "* ]]; then
            echo "fuzz weights       skipped (FUZZ_FEATURES=weights builds it; it needs candle)"
            continue
        fi
        run_one "$t" "$@" || failed+=("$t")
    done
    if [ ${#failed[@]} -ne 0 ]; then
        echo "fuzz: crashes in: ${failed[*]} (reproducers under fuzz/artifacts/)" >&2
        exit 1
    fi
else
    run_one "$what" "$@"
fi
