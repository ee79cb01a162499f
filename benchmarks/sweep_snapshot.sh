# Sourced by the long-run scripts (benchmarks/from_scratch_variants.sh, gains_learner.sh): on a machine with no sweep
# in $D yet, copy in the sweep's committed snapshot (benchmarks/results/campaign/<sweep name>, written by
# `bash benchmarks/campaign_snapshot.sh DIR`): its settings and its evaluated trials, so that `sweep --resume` reruns
# none of them. Needs D (the sweep directory); sets SNAPSHOT. With SEEDS (e.g. 2 or 0,1,2) and STEPS set, only a
# snapshot of those seeds and steps is resumed: a request for other seeds or a longer run starts its own sweep (the
# sweep's name carries neither, and resuming the snapshot would run its seeds, not the ones asked for).
SNAPSHOT="benchmarks/results/campaign/$(basename "$D")"
if [ ! -f "$D/sweep.json" ] && [ -f "$SNAPSHOT/sweep.json" ]; then
  if [ -n "${SEEDS:-}" ] && [ -n "${STEPS:-}" ] && ! python - "$SNAPSHOT/sweep.json" "$SEEDS" "$STEPS" <<'PY'
import json, sys
sweep = json.load(open(sys.argv[1]))
seeds = sorted(str(s).strip() for s in sweep.get("seeds", []))
same = seeds == sorted(s.strip() for s in sys.argv[2].split(",")) and int(sweep.get("total_steps", -1)) == int(sys.argv[3])
sys.exit(0 if same else 1)
PY
  then
    echo "the snapshot $SNAPSHOT holds other seeds or steps than SEEDS=$SEEDS STEPS=$STEPS; not resumed from it"
  else
    mkdir -p "$D" && cp -r "$SNAPSHOT/." "$D/"
    echo "resuming the sweep from its snapshot $SNAPSHOT ($(ls "$SNAPSHOT/trials" 2>/dev/null | wc -l) evaluated trials)"
  fi
fi
