#!/bin/sh
# Velocity (lsq / robust x learned / CFAR depth) and map (learned / CFAR vs
# the LiDAR map) on held-out generated sequences (synthetic; the shipped
# weights were trained on seeds 11-13). Tables land in out/heldout_eval/.
#   cargo build --release && sh docs/heldout_eval/run.sh
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
work=$root/out/heldout_eval/graphs
mkdir -p "$work"
for cfg in "hallway 1" "hallway 2" "lab 1" "office 5"; do
  set -- $cfg
  sed "s/SEQNAME/$1$2/; s/SEQ/sim $1 $2/g" "$here/template.toml" > "$work/run.toml"
  "$root/target/release/radarflow" run "$work/run.toml" --no-progress \
    --set radar.scene="$1" --set radar.seed="$2"
done
cat "$root"/out/heldout_eval/vel_*.md
cat "$root"/out/heldout_eval/map/*_eval.md
