#!/usr/bin/env bash
# The robust agent of issue 26: SAC on terrain_trot_energy (slopes, bumps, pushes drawn per episode at a curriculum
# level that rises with the goals reached, domain randomisation scaled with the level), IMU noise at legged_gym's
# training scales, the critic reading the privileged state and the actor the IMU history only.
#
#   PATH=$HOME/venv/bin:$PATH nohup taskset -c 1 bash benchmarks/terrain_agent.sh $HOME/terrain > $HOME/terrain.log 2>&1 &
#
# Each seed is one `python -m laelaps_dmc.train` run, started at the tuned gait (--preset sample_efficient) with a
# weaker hold on it than on flat ground (prior_weight 0.1: the feedback a slope or a push needs is a departure
# from the constant gait), STEPS agent steps, its evaluations at the curriculum's top level (the benchmark's
# hardest conditions; training/build.TERRAIN_EVALUATION) keeping the best-return actor. Seeds run one after
# another; a killed run resumes from its checkpoint when the script is started again with the same DIR, at its
# stored curriculum level (a finished run's resume ends at once). Measured: 35790 steps in 71 min on one core while the
# other trained too (8.4 agent steps/s), so 60000 steps ~2 h per seed; 120000 steps took 11 791 s of training (seed
# 1, 2026-12-25, mostly beside another run). Recipes run since (docs/results.md, "Off flat ground"):
#   STEPS=120000 TREADMILL_SHARE=0.2 TRAIN_ARGS="--keep_eval_actors"               a fifth of the episodes on the treadmill
#   KWARGS='{"privileged_state": true, "imu_noise": 1.0, "gains_in_action": true, "action_blend": 0.1}'
#                                       the PV gains in the action, started at agents/tuned_gait_gains/gait.json
#   KWARGS='{"privileged_state": true, "imu_noise": 1.0, "speed_cap": 0.3}' STEPS=120000 TRAIN_ARGS="--keep_eval_actors"
#                                       progress rewarded up to 0.3 m/s only (the treadmill's belt averages 0.25)
set -uo pipefail
DIR=${1:?usage: bash benchmarks/terrain_agent.sh DIR  (outside the work tree)}
STEPS=${STEPS:-60000}
# The curriculum task: terrain_trot_energy (eq. 9) or terrain_trot_cot (the energy priced as the CoT prices it).
TASK=${TASK:-terrain_trot_energy}
# The task arguments (e.g. KWARGS='{"privileged_state": true, "imu_noise": 1.0, "terrain_min_share": 0.5}').
KWARGS=${KWARGS:-'{"privileged_state": true, "imu_noise": 1.0}'}
SEEDS=${SEEDS:-0 1 2}
# The share of episodes on the changing treadmill (train --treadmill_share; 0 = none, the first recipe).
TREADMILL_SHARE=${TREADMILL_SHARE:-0}
# Agent steps between the evaluations at the curriculum's top level (2000 steps = 1000 s of simulation at the
# paper's 0.5 s agent step; with "control_timestep": 0.1 in KWARGS, 10000 steps are the same simulated time).
EVAL_EVERY=${EVAL_EVERY:-2000}
# A cap on the training wall-clock in seconds (train --max_train_seconds; 0 = none, STEPS alone ends the run).
MAX_TRAIN_SECONDS=${MAX_TRAIN_SECONDS:-0}
# Further train flags, after the recipe's own so they win (e.g. TRAIN_ARGS="--target_entropy -24 --actor_lr 1e-4").
TRAIN_ARGS=${TRAIN_ARGS:-}
# A snapshot folder of benchmarks/run_snapshot.sh (e.g. benchmarks/results/terrain_runs/<recipe>): a seed that DIR
# does not hold yet but the snapshot does is copied in and resumed without its replay buffer
# (--resume_without_replay), so a run longer than a session goes on on the next machine.
SNAPSHOT=${SNAPSHOT:-}
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl}
mkdir -p "$DIR"  # the seeds' logs sit beside their run directories
for seed in $SEEDS; do
  D="$DIR/terrain_seed$seed"
  RESUME=""
  if [ ! -f "$D/checkpoint.pt" ] && [ -n "$SNAPSHOT" ] && [ -f "$SNAPSHOT/terrain_seed$seed/checkpoint.pt" ]; then
    mkdir -p "$D" && cp -r "$SNAPSHOT/terrain_seed$seed/." "$D/"
    RESUME="--resume --resume_without_replay"
    echo "seed $seed: copied from the snapshot $SNAPSHOT; resuming without its replay buffer"
  elif [ -f "$D/checkpoint.pt" ]; then
    RESUME="--resume"
  fi
  LOG="$DIR/terrain_seed$seed.log"
  python -m laelaps_dmc.train --task "$TASK" --seed "$seed" --logdir "$D" --total_steps "$STEPS" \
      --task_kwargs "$KWARGS" --preset sample_efficient --prior_weight 0.1 \
      --keep_best return --eval_every "$EVAL_EVERY" --max_train_seconds "$MAX_TRAIN_SECONDS" --eval_episodes 5 \
      --torch_threads 1 --noprogress \
      --treadmill_share "$TREADMILL_SHARE" $TRAIN_ARGS $RESUME 2>&1 | tee -a "$LOG"
  # A run stopped by a signal exits 0 with its checkpoint written: stop here rather than start the next seed.
  if tail -n 3 "$LOG" | grep -q "stopped by signal"; then
    echo "seed $seed was stopped before its last step; run this script again with the same DIR to resume it"
    exit 130
  fi
done
