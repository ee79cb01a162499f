#!/usr/bin/env bash
# Copies what the campaign has finished so far into the work tree, for committing as results arrive: each sweep's
# results.csv and sweep.json (its settings: a later machine can resume the sweep from the snapshot, its evaluated
# trials not rerun) and, of every evaluated trial, evaluation.json, metrics.csv, config.json, policy.pt and
# best_policy.pt (no checkpoints or replay buffers).
#
#   bash benchmarks/campaign_snapshot.sh $HOME/campaign && git add benchmarks/results/campaign
set -euo pipefail
DIR=${1:?usage: bash benchmarks/campaign_snapshot.sh DIR}
OUT="$(cd "$(dirname "$0")" && pwd)/results/campaign"
for sweep in "$DIR"/*/; do
  name=$(basename "$sweep")
  [ -f "$sweep/results.csv" ] || continue
  mkdir -p "$OUT/$name"
  cp "$sweep/results.csv" "$OUT/$name/"
  if [ -f "$sweep/sweep.json" ]; then cp "$sweep/sweep.json" "$OUT/$name/"; fi
  for trial in "$sweep"/trials/*/; do
    [ -f "$trial/evaluation.json" ] || continue
    dest="$OUT/$name/trials/$(basename "$trial")"
    mkdir -p "$dest"
    cp "$trial"/{evaluation.json,metrics.csv,config.json,policy.pt} "$dest/"
    if [ -f "$trial/best_policy.pt" ]; then cp "$trial/best_policy.pt" "$dest/"; fi  # train --keep_best
  done
done
echo "snapshot of $DIR in $OUT"
