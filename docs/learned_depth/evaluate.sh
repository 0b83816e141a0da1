#!/bin/sh
# Learned depth vs CFAR on held-out simulated sequences (synthetic data):
# graphs/learned_vs_cfar.toml over hallway and lab seeds 1-4 (the sequences of
# the README's CFAR table; training used seeds 11-13) and office seed 5 (a
# scene kind never trained on), FRAMES frames each. Then tables.py prints the
# Table 5.2 and Table 5.3 shaped summaries.
#
#   cargo build --release && sh docs/learned_depth/evaluate.sh [FRAMES]
set -e
FRAMES=${1:-20}
BIN=${RADARFLOW:-target/release/radarflow}
rm -f out/learned_vs_cfar/eval*.json out/learned_vs_cfar/eval*.md
for seq in "hallway 1" "hallway 2" "hallway 3" "hallway 4" "lab 1" "lab 2" "lab 3" "lab 4" "office 5"; do
  set -- $seq
  name="sim $1 $2"
  "$BIN" run graphs/learned_vs_cfar.toml --no-progress \
    --set "radar.scene=\"$1\"" --set "radar.seed=$2" --set "radar.frames=$FRAMES" \
    --set "eval_net.sequence=\"$name\"" --set "eval_std.sequence=\"$name\"" \
    --set "eval_cfar.sequence=\"$name\"" > /dev/null
  echo "done: $name"
done
python3 docs/learned_depth/tables.py out/learned_vs_cfar
