#!/usr/bin/env bash
# After the campaign: does keeping the best actor, instead of the last, give a learned trot below the tuned gait?
#
#   nohup bash benchmarks/keep_best.sh $HOME/campaign > $HOME/keep_best.log 2>&1 &
#
# In the campaign's w_en front two runs' evaluations went below the tuned gait's CoT mid-run (0.881 at w_en = 3e-2,
# 0.898 at 1e-3, on their 5 fixed training-evaluation episodes) and ended above it: each run kept only its last
# actor. This sweep trains trot_energy at the paper's w_en (3e-4) and at 3e-2, seeds 0 and 1, with the campaign's
# settings, keeps the lowest-CoT evaluation that reached every goal (train --keep_best cost_of_transport) and scores
# that actor on the 10 unseen episodes (sweep --final_policy best). 4 trials of ~32 min, two at a time: ~1.1 h on
# two cores. Resumable like the campaign: run it again with the same DIR.
set -uo pipefail
DIR=${1:?usage: bash benchmarks/keep_best.sh DIR  (the campaign directory, outside the work tree)}
STEPS=${STEPS:-20000}
# prior_weight 0: the campaign's settings, from before the preset gained the prior term (BUILD_NOTES.md).
RUN='{"eval_every": 1000, "eval_episodes": 5, "keep_best": "cost_of_transport", "prior_weight": 0}'
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl}
D="$DIR/keep_best"
if [ -f "$D/sweep.json" ]; then
  python -m laelaps_dmc.sweep --logdir "$D" --resume
else
  python -m laelaps_dmc.sweep --logdir "$D" --tasks trot_energy --w_en 3e-4,3e-2 --seeds 0,1 \
      --preset sample_efficient --total_steps "$STEPS" --run_kwargs "$RUN" --final_policy best
fi
