#!/usr/bin/env bash
# Does holding the actor near the tuned gait (train --prior_weight) give a learned trot below the tuned gait?
#
#   nohup bash benchmarks/prior_weight.sh $HOME/campaign > $HOME/prior_weight.log 2>&1 &
#
# The campaign's learners start at the tuned gait (preset sample_efficient) and drift off it: their CoT rises after
# the actor's first updates and rarely comes back below the gait's. This sweep adds the TD3+BC-style prior term
# at TD3+BC's own strength (prior_weight 0.4 = their alpha 2.5) to the campaign's settings, keeps the lowest-CoT
# evaluation that reached every goal (train --keep_best cost_of_transport) and scores that actor on the 10 unseen
# episodes (sweep --final_policy best): trot_energy at the paper's w_en (3e-4) and at 3e-2, seeds 0 and 1, 12000
# steps (the campaign's best evaluations came at steps 9000-18000). 4 trials of ~20 min, two at a time: ~45 min on
# two cores. Resumable: run it again with the same DIR.
set -uo pipefail
DIR=${1:?usage: bash benchmarks/prior_weight.sh DIR  (the campaign directory, outside the work tree)}
STEPS=${STEPS:-12000}
PRIOR_WEIGHT=${PRIOR_WEIGHT:-0.4}
RUN="{\"eval_every\": 1000, \"eval_episodes\": 5, \"keep_best\": \"cost_of_transport\", \"prior_weight\": $PRIOR_WEIGHT}"
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl}
D="$DIR/prior_weight_$PRIOR_WEIGHT"
if [ -f "$D/sweep.json" ]; then
  python -m laelaps_dmc.sweep --logdir "$D" --resume
else
  python -m laelaps_dmc.sweep --logdir "$D" --tasks trot_energy --w_en 3e-4,3e-2 --seeds 0,1 \
      --preset sample_efficient --total_steps "$STEPS" --run_kwargs "$RUN" --final_policy best
fi
