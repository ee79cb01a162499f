#!/usr/bin/env bash
# The reward-variant campaign on one machine, one trial per core, resumable: run it again with the same DIR after a kill and
# every sweep continues from its trials' checkpoints (finished trials are not run again). The sweeps run in the
# order (a), (c), (b): the w_en front says most about the energy term, so it comes before the paper's own SAC.
#
#   nohup bash benchmarks/campaign.sh $HOME/campaign > $HOME/campaign.log 2>&1 &
#
# (a) the four reward variants x 3 seeds with PRESET (default: sample_efficient, the sample-efficiency race's winner);
# (b) the paper's SAC (preset paper) on trot and trot_energy x 2 seeds;
# (c) w_en on trot_energy x 2 seeds with PRESET; w_en = 3e-4 is (a)'s trot_energy seeds 0 and 1, which the report
#     joins to the front. Every trial evaluates 5 fixed episodes every 1000 steps (its learning curve and the
#     convergence check) and 10 unseen ones (seeds 100-109) at the end. Then benchmarks/campaign_report.py ships the
#     median seed of each variant and writes agents/results.csv and docs/results/.
set -uo pipefail
DIR=${1:?usage: bash benchmarks/campaign.sh DIR  (a directory outside the work tree)}
PRESET=${PRESET:-sample_efficient}
STEPS=${STEPS:-20000}
# prior_weight 0: the campaign ran sample_efficient before the preset gained the prior term (BUILD_NOTES.md).
RUN='{"eval_every": 1000, "eval_episodes": 5, "prior_weight": 0}'
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl}

sweep() {  # sweep DIR FLAGS...: a new sweep, or --resume of the one already in DIR
  local d=$1; shift
  if [ -f "$d/sweep.json" ]; then
    python -m laelaps_dmc.sweep --logdir "$d" --resume
  else
    python -m laelaps_dmc.sweep --logdir "$d" "$@"
  fi || echo "campaign: the sweep in $d ended with status $? (see its trials' train.log); going on" >&2
}

sweep "$DIR/variants" --tasks trot,trot_energy,trot_mech_energy,trot_joint_accel --seeds 0,1,2 --preset "$PRESET" \
    --total_steps "$STEPS" --run_kwargs "$RUN"
sweep "$DIR/w_en" --tasks trot_energy --w_en 0,1e-3,3e-3,1e-2,3e-2 --seeds 0,1 --preset "$PRESET" \
    --total_steps "$STEPS" --run_kwargs "$RUN"
sweep "$DIR/paper" --tasks trot,trot_energy --seeds 0,1 --preset paper --total_steps "$STEPS" --run_kwargs "$RUN"
python benchmarks/campaign_report.py --variants "$DIR/variants" --paper "$DIR/paper" --w_en "$DIR/w_en" --ship
