#!/usr/bin/env bash
# Does a learner started at the tuned gait-plus-gains (agents/tuned_gait_gains/gait.json) beat it? (issue 27, item 3)
#
#   nohup taskset -c 0 bash benchmarks/gains_learner.sh $HOME/gains > $HOME/gains_learner.log 2>&1 &
#   TASK=trot_cot_gains nohup taskset -c 1 bash benchmarks/gains_learner.sh $HOME/gains > $HOME/cot_gains.log 2>&1 &
#
# trot_energy_gains (the 16-number action: eq. (10)'s gait per leg, then Kp, Kv of the hips and of the knees) with
# the sample_efficient preset's start (the untrained actor acts the prior and explores near it, 2000 critic-only
# updates, alpha 0.1), the prior moved to the gait-plus-gains file, the TD3+BC term holding the actor near it
# (prior_weight 0.4), the lowest-CoT evaluation that reached every goal kept (--keep_best cost_of_transport) and scored
# on the 10 unseen episodes (seeds 100-109; sweep --final_policy best). The held trot_energy agent's protocol
# (benchmarks/prior_weight.sh) on the gains task: 3 seeds x 12000 steps, ~25 min each on one core; `taskset -c 0`
# makes Ray see one core, so the trials run one after another. TASK=trot_cot_gains runs the same learner on the
# reward that prices the CoT (BUILD_NOTES, "A reward that prices the CoT"). BLEND=0.1 lets each new action take over
# from the last along 0.1 s (task argument action_blend: continuous set-points at the step changes) and names the
# sweep ${TASK}_blend0.1_held. PRIOR=agents/tuned_gait_gains/no_clip_gait_local.json starts the learner at another
# constant (here the best one that never clips, tune_gait --no_torque_limit) and adds the file's name to the sweep's
# (${TASK}_blend0.1_no_clip_gait_local_held). MAX_YAW=0.1 keeps only an evaluation whose mean max |yaw| is at most
# 0.1 rad (--keep_best_max_yaw: issue 27's agent must hold its heading) and adds _yaw0.1 to the sweep's name.
# W_TORQUE=2 adds the torque-limit cost (task argument w_torque_limit, BUILD_NOTES "Reward, energy and CoT") and
# _torque2 to the name. W_HIT=1 costs each step that meets a torque limit after the first gait cycle, however
# briefly (task argument w_limit_hit: the liftoff's one-tick clip too) and adds _hit1. KV_HIP_MAX=45 caps the hips' Kv in the action at 45 N m s/rad (task argument gain_upper: the
# hip damping under which the gait-plus-gains never meets its torque limit at liftoff, BUILD_NOTES "Where the hips
# hit their limit") and adds _kvhip45 to the name. SWING_KV_HIP_MAX=45 (with PHASE=1) caps the swing set's hip Kv
# alone (task argument swing_gain_upper: the stance keeps its damping) and adds _swingkv45 after _phase;
# SWING_KP_HIP_MAX=2144 caps the swing set's hip Kp the same way (_swingkp2144, before _swingkv). KEEP_NO_LIMIT=1 keeps only an evaluation in which no motor sat at its
# torque limit after the first gait cycle (--keep_best_no_torque_limit) and adds _keepnolimit to the name. CAT=0.5
# ends a training episode at a step with a motor at its torque limit with probability 0.5 (--torque_limit_termination:
# constraints as terminations, the evaluations untouched) and adds _cat0.5 to the name. CAT_START=6000 turns CaT on
# only from agent step 6000 (--torque_limit_termination_start: the trot found first, its limit hits unlearned after)
# and adds _catfrom6000. PHASE=1 puts a stance and a
# swing set of the four gains into the action (task argument phase_gains; PRIOR must then hold 20 numbers, e.g. a
# tune_gait search with phase_gains) and adds _phase to the name. PRIOR_BOX=0.1 makes the learner a bounded residual
# on the prior: its action box is the prior +- 0.1 of each entry's range (--prior_box), and adds _box0.1 to the
# name. ACTOR_LR=3e-5 gives the actor its own, slower learning rate (--actor_lr; the critics keep 3e-4) and adds
# _alr3e-5 to the name. TARGET_ENTROPY=-60 sets SAC's entropy target (--target_entropy; default -dim(action), -20 with
# PHASE=1; -3 per dimension as the from_scratch preset's, so a near-deterministic actor may stay where the prior sits
# on an edge of the box, BUILD_NOTES "From scratch: the entropy target keeps SAC off the efficient corner") and adds
# _te-60 to the name. CRITIC=layernorm puts LayerNorm into the critics (--algo droq, dropout 0, one update per step)
# and adds _ln to the name. PRIOR_WEIGHT=2 sets the TD3+BC term's weight (default 0.4) and adds _pw2.
# PRIOR_MAP=symmetric maps the agent's action around the prior with one scale each way, clipped at the bounds
# (--prior_map; the prior's corner entries then sit inside tanh's linear range) and adds _symmetric.
# KEEP_EVAL_ACTORS=1 also writes every evaluation's actor (--keep_eval_actors; training and the kept actor unchanged,
# so the sweep keeps its name). DRY_RUN=1 prints the sweep directory, task arguments and run arguments and stops.
# Resumable: run it again with the same DIR and settings. It outlives a machine through its snapshot
# (`bash benchmarks/campaign_snapshot.sh DIR`, committed as trials finish, in benchmarks/results/campaign/<sweep>): on
# a new machine, with no sweep in DIR yet, the snapshot's settings and evaluated trials are copied in first.
set -uo pipefail
DIR=${1:?usage: bash benchmarks/gains_learner.sh DIR  (outside the work tree)}
STEPS=${STEPS:-12000}
SEEDS=${SEEDS:-0,1,2}
TASK=${TASK:-trot_energy_gains}
BLEND=${BLEND:-0}
cd "$(dirname "$0")/.."
PRIOR=$(realpath "${PRIOR:-agents/tuned_gait_gains/gait.json}")
[ -f "$PRIOR" ] || { echo "PRIOR=$PRIOR: no such file (a tune_gait JSON, e.g. agents/tuned_gait_gains/gait.json)" >&2; exit 2; }
PRIOR_TAG=""
[ "$(basename "$PRIOR")" != "gait.json" ] && PRIOR_TAG="_$(basename "$PRIOR" .json)"
YAW_RUN=""
# add_run VAR KEY TAG: where $VAR is set and not 0, "KEY": $VAR joins the run's train flags and _TAG$VAR the sweep's
# name.
add_run() {
  local value="${!1:-0}"
  [ "$value" = "0" ] && return 0
  YAW_RUN="$YAW_RUN, \"$2\": $value"
  PRIOR_TAG="${PRIOR_TAG}_$3$value"
}
add_run MAX_YAW keep_best_max_yaw yaw
if [ "${KEEP_NO_LIMIT:-0}" = "1" ]; then
  YAW_RUN="$YAW_RUN, \"keep_best_no_torque_limit\": true"
  PRIOR_TAG="${PRIOR_TAG}_keepnolimit"
fi
add_run CAT torque_limit_termination cat
add_run CAT_START torque_limit_termination_start catfrom
add_run PRIOR_BOX prior_box box
add_run ACTOR_LR actor_lr alr
add_run TARGET_ENTROPY target_entropy te
if [ -n "${PRIOR_MAP:-}" ] && [ "$PRIOR_MAP" != "piecewise" ]; then
  YAW_RUN="$YAW_RUN, \"prior_map\": \"$PRIOR_MAP\""
  PRIOR_TAG="${PRIOR_TAG}_$PRIOR_MAP"
fi
if [ "${KEEP_EVAL_ACTORS:-0}" = "1" ]; then
  YAW_RUN="$YAW_RUN, \"keep_eval_actors\": true"
fi
ALGO_FLAG=()
if [ "${CRITIC:-}" = "layernorm" ]; then
  # DroQ's critic layout (LayerNorm after each hidden Linear) with its dropout off and one update per agent step:
  # SAC's own update, only the critics normalised (the layer normalisation that keeps Q from growing without bound
  # off the data, Ball et al. 2023, RLPD), the lever left after the critic diverged in the box passes.
  ALGO_FLAG=(--algo droq)
  YAW_RUN="$YAW_RUN, \"dropout\": 0.0, \"utd_ratio\": 1.0"
  PRIOR_TAG="${PRIOR_TAG}_ln"
elif [ -n "${CRITIC:-}" ]; then
  echo "CRITIC=$CRITIC: not a critic layout; allowed: layernorm (or unset: SAC's plain MLP critics)" >&2; exit 2
fi
PRIOR_WEIGHT=${PRIOR_WEIGHT:-0.4}
[ "$PRIOR_WEIGHT" != "0.4" ] && PRIOR_TAG="${PRIOR_TAG}_pw$PRIOR_WEIGHT"
RUN="{\"eval_every\": 1000, \"eval_episodes\": 5, \"keep_best\": \"cost_of_transport\", \"prior_weight\": $PRIOR_WEIGHT, \"action_prior\": \"$PRIOR\"$YAW_RUN}"
export MUJOCO_GL=${MUJOCO_GL:-egl}
W_TORQUE=${W_TORQUE:-0}
KW=()
[ "$BLEND" != "0" ] && KW+=("\"action_blend\": $BLEND")
if [ "$W_TORQUE" != "0" ]; then
  KW+=("\"w_torque_limit\": $W_TORQUE")
  PRIOR_TAG="${PRIOR_TAG}_torque$W_TORQUE"
fi
W_HIT=${W_HIT:-0}
if [ "$W_HIT" != "0" ]; then
  KW+=("\"w_limit_hit\": $W_HIT")
  PRIOR_TAG="${PRIOR_TAG}_hit$W_HIT"
fi
KV_HIP_MAX=${KV_HIP_MAX:-0}
if [ "$KV_HIP_MAX" != "0" ]; then
  KW+=("\"gain_upper\": [5000, $KV_HIP_MAX, 5000, 180]")
  PRIOR_TAG="${PRIOR_TAG}_kvhip$KV_HIP_MAX"
fi
if [ "${PHASE:-0}" = "1" ]; then
  KW+=("\"phase_gains\": true")
  PRIOR_TAG="${PRIOR_TAG}_phase"
fi
SWING_KP_HIP_MAX=${SWING_KP_HIP_MAX:-0}
SWING_KV_HIP_MAX=${SWING_KV_HIP_MAX:-0}
if [ "$SWING_KP_HIP_MAX" != "0" ] || [ "$SWING_KV_HIP_MAX" != "0" ]; then
  SKP=5000; SKV=120
  if [ "$SWING_KP_HIP_MAX" != "0" ]; then SKP=$SWING_KP_HIP_MAX; PRIOR_TAG="${PRIOR_TAG}_swingkp$SWING_KP_HIP_MAX"; fi
  if [ "$SWING_KV_HIP_MAX" != "0" ]; then SKV=$SWING_KV_HIP_MAX; PRIOR_TAG="${PRIOR_TAG}_swingkv$SWING_KV_HIP_MAX"; fi
  KW+=("\"swing_gain_upper\": [$SKP, $SKV, 5000, 180]")
fi
TASK_KWARGS="{$(IFS=,; echo "${KW[*]}")}"
D="$DIR/${TASK}${PRIOR_TAG}_held"
[ "$BLEND" != "0" ] && D="$DIR/${TASK}_blend${BLEND}${PRIOR_TAG}_held"
[ -n "${DRY_RUN:-}" ] && { echo "$D $TASK_KWARGS $RUN"; exit 0; }
source benchmarks/sweep_snapshot.sh
if [ -f "$D/sweep.json" ]; then
  python -m laelaps_dmc.sweep --logdir "$D" --resume
else
  python -m laelaps_dmc.sweep --logdir "$D" --tasks "$TASK" --seeds "$SEEDS" --task_kwargs "$TASK_KWARGS" \
      --preset sample_efficient ${ALGO_FLAG[@]+"${ALGO_FLAG[@]}"} --total_steps "$STEPS" --run_kwargs "$RUN" --final_policy best
fi
