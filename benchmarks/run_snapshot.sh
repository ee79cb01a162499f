#!/usr/bin/env bash
# Copies the training runs under DIR (each a train --logdir holding checkpoint.pt) into OUT in the work tree, for
# committing while they train, so a run can outlive its machine: checkpoint.pt (learner, optimisers, counters,
# curriculum level; a few MB), config.json, metrics.csv, policy.pt, best_policy.pt and eval_actors/. The replay
# buffer stays behind (~1 MB per 1000 transitions): on a new machine benchmarks/terrain_agent.sh with SNAPSHOT=OUT
# copies a run back and resumes it with --resume --resume_without_replay (the restored policy refills the buffer).
#
#   bash benchmarks/run_snapshot.sh $HOME/terrain benchmarks/results/terrain_runs/<recipe> && git add benchmarks/results/terrain_runs
#
# Each file is copied to a temporary name and renamed, so a snapshot taken while a run writes its checkpoint holds
# a whole file (train writes checkpoint.pt atomically too); metrics.csv rows past the checkpoint's step are dropped
# by the resume.
set -euo pipefail
DIR=${1:?usage: bash benchmarks/run_snapshot.sh DIR OUT}
OUT=${2:?usage: bash benchmarks/run_snapshot.sh DIR OUT}
copy() {  # copy SRC DEST_DIR: whole or not at all
  cp "$1" "$2/.$(basename "$1").tmp" && mv "$2/.$(basename "$1").tmp" "$2/$(basename "$1")"
}
found=0
for run in "$DIR"/*/; do
  [ -f "$run/checkpoint.pt" ] || continue
  dest="$OUT/$(basename "$run")"
  mkdir -p "$dest"
  # The checkpoint last: a kill mid-snapshot leaves the previous snapshot's checkpoint with metrics no older.
  for name in config.json metrics.csv policy.pt best_policy.pt; do
    if [ -f "$run/$name" ]; then copy "$run/$name" "$dest"; fi
  done
  if [ -d "$run/eval_actors" ]; then
    mkdir -p "$dest/eval_actors"
    for actor in "$run"/eval_actors/*.pt; do
      [ -f "$actor" ] && [ ! -f "$dest/eval_actors/$(basename "$actor")" ] && copy "$actor" "$dest/eval_actors"
    done
  fi
  copy "$run/checkpoint.pt" "$dest"
  found=$((found + 1))
done
[ "$found" -gt 0 ] || { echo "no training run (a folder with checkpoint.pt) under $DIR" >&2; exit 1; }
echo "snapshot of $found run(s) of $DIR in $OUT"
