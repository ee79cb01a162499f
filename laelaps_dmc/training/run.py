"""`Run`: the state a checkpoint holds (learner, replay buffer, counters, stats), its evaluations, and the writing of
checkpoint.pt, policy.pt, best_policy.pt and the metrics.csv rows.

Checkpoint format: BUILD_NOTES.md, "Training"; the helpers are `laelaps_dmc.learning.checkpoints`.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any, Dict

import torch

from laelaps_dmc import config as config_lib
from laelaps_dmc.config import RunConfig
from laelaps_dmc.learning import checkpoints
from laelaps_dmc.learning.checkpoints import CheckpointError
from laelaps_dmc.training.best import BEST_EVAL_KEYS, beats, best_evaluation, evaluation_score
from laelaps_dmc.training.logdir import BEST_POLICY_FILE, CHECKPOINT_FILE, EVAL_ACTORS_DIR, POLICY_FILE, REPLAY_DIR


class Run:
    """The state a checkpoint holds, and the writing of checkpoint.pt, policy.pt and the log rows."""

    def __init__(self, cfg: RunConfig, learner, replay, eval_env, env_info: Dict[str, Any], config_json, log):
        self.cfg, self.learner, self.rb, self.eval_env, self.env_info = cfg, learner, replay, eval_env, env_info
        self.config_json, self.log = config_json, log
        # skipped_updates: the gradient steps a resume without its replay buffer did not take while the buffer
        # refilled (up to refill_rows rows), so the update schedule does not make them up at once afterwards.
        self.counters = {"step": 0, "updates": 0, "episodes": 0, "batches": 0, "resumes": 0, "train_seconds": 0.0,
                         "skipped_updates": 0, "refill_rows": 0}
        self.stats: Dict[str, Any] = {"last_episode": {}, "last_eval": {}, "last_losses": {}}
        self.undo_window = cfg.checkpoint_every + cfg.frames_per_batch

    def path(self, name):
        return os.path.join(self.cfg.logdir, name)

    def restore(self, ckpt, without_replay: bool = False):
        """The checkpoint's learner, counters, stats, replay buffer and RNG states.

        without_replay: the buffer's files are gone (a run carried to another machine by its checkpoint.pt alone):
        the buffer starts empty and the updates wait until the restored policy has refilled it with
        max(learning_starts, batch_size) rows."""
        self.learner.load_state_dict(ckpt["learner"])
        self.counters.update({k: (float(v) if k == "train_seconds" else int(v)) for k, v in ckpt["counters"].items()})
        self.stats.update(ckpt.get("stats", {}))
        if without_replay:
            self.counters["refill_rows"] = max(self.cfg.learner.learning_starts, self.cfg.learner.batch_size)
        else:
            checkpoints.restore_replay(self.rb, ckpt["replay"], self.path(REPLAY_DIR))
            if len(self.rb) != int(ckpt["replay"]["len"]):
                raise CheckpointError(f"replay buffer restored with {len(self.rb)} rows, the checkpoint says "
                                      f"{ckpt['replay']['len']}")
        checkpoints.set_rng_state(ckpt["rng"])
        self.counters["resumes"] += 1
        # A kill between writing best_policy.pt and the next checkpoint leaves the file ahead of the checkpoint:
        # the file is what the user has, so it is the bar later evaluations must clear.
        on_disk = best_evaluation(self.path(BEST_POLICY_FILE))
        if on_disk and on_disk.get("criterion") == self.cfg.keep_best and \
                beats(on_disk["score"], self.cfg.keep_best, self.stats.get("best_eval")):
            self.stats["best_eval"] = on_disk

    def policy_file(self):
        from laelaps_dmc.learning import policy as policy_lib
        info = self.env_info
        return policy_lib.policy_data(
            task_name=self.cfg.task, obs_dim=info["obs_dim"], action_dim=info["action_dim"],
            observation_keys=info["observation_keys"], action_low=info["action_low"],
            action_high=info["action_high"], actor_mlp=self.learner.actor_mlp(),
            hidden_sizes=self.cfg.learner.hidden_sizes, activation=self.cfg.learner.activation,
            step=self.counters["step"], config={k: v for k, v in self.config_json.items() if k != "resumes"},
            prior=info["action_prior"], prior_map=info.get("action_prior_map", "piecewise"))

    def checkpoint(self):
        data = {"format": checkpoints.CHECKPOINT_FORMAT, "version": checkpoints.CHECKPOINT_VERSION,
                "task": self.cfg.task, "obs_dim": self.env_info["obs_dim"], "action_dim": self.env_info["action_dim"],
                "config": config_lib.flat_fields(self.cfg), "counters": dict(self.counters), "stats": self.stats,
                "learner": self.learner.state_dict(), "rng": checkpoints.rng_state(),
                "replay": checkpoints.replay_state(self.rb, self.undo_window, self.path(REPLAY_DIR))}
        # The policy first: a kill between the two leaves the older checkpoint, which a resume rewrites anyway.
        checkpoints.save_checkpoint(self.path(POLICY_FILE), self.policy_file())
        checkpoints.save_checkpoint(self.path(CHECKPOINT_FILE), data)

    def add_batch(self, batch):
        from laelaps_dmc.learning import agent as agent_lib, run_log
        n = batch.numel()
        self.counters["step"] += n
        self.counters["batches"] += 1
        keys = agent_lib.REPLAY_KEYS + tuple(k for k in agent_lib.OPTIONAL_REPLAY_KEYS if k in batch.keys(True))
        self.rb.extend(batch.select(*keys))
        level = run_log.last_episode_value(batch, "terrain_level")
        if level is not None and math.isfinite(level):  # the curriculum's level, where a resumed run starts (NaN: a
            # treadmill episode of --treadmill_share, which has no level)
            self.stats["terrain_level"] = level
        for row in run_log.episode_records(batch):
            self.counters["episodes"] += 1
            self.stats["last_episode"] = row
            self._log("episode", **row)
        return n

    def learn(self, n_updates: int) -> Dict[str, float]:
        outs = [self.learner.update(self.rb.sample()) for _ in range(n_updates)]
        self.counters["updates"] += n_updates
        # Means over the block; a key no update of the block returned (e.g. CrossQ's delayed actor) is left out.
        mean = {k: float(torch.stack([o[k] for o in outs if k in o]).mean()) for k in self.learner.LOG_KEYS
                if any(k in o for o in outs)}
        self.stats["last_losses"] = mean
        return mean

    def evaluate(self):
        """The same `eval_episodes` seeded episodes every time (the eval env is reseeded), logged with the training
        wall-clock so far. Returns the seconds it took, which are not training time."""
        t0 = time.perf_counter()
        self.eval_env.set_seed(self.cfg.seed + 10_000)
        result = evaluate(self.eval_env, self.learner.policy, self.cfg.eval_episodes)
        result["train_seconds"] = self.counters["train_seconds"]
        self.stats["last_eval"] = result
        self._log("eval", **result)
        self._keep_if_best(result)
        if self.cfg.keep_eval_actors:  # for a later choice among them on held-out episodes (model selection)
            os.makedirs(self.path(EVAL_ACTORS_DIR), exist_ok=True)
            name = os.path.join(EVAL_ACTORS_DIR, f"step_{self.counters['step']:08d}.pt")
            checkpoints.save_checkpoint(self.path(name), {**self.policy_file(), "evaluation": dict(result)})
        return time.perf_counter() - t0

    def _keep_if_best(self, result):
        """Writes best_policy.pt when this evaluation beats the best so far by --keep_best."""
        criterion = self.cfg.keep_best
        score = evaluation_score(result, criterion, self.cfg.keep_best_max_yaw,
                                 self.cfg.keep_best_no_torque_limit)
        if score is None or not beats(score, criterion, self.stats.get("best_eval")):
            return
        self.stats["best_eval"] = {"criterion": criterion, "score": score, "step": self.counters["step"],
                                   **{k: float(result[k]) for k in BEST_EVAL_KEYS if result.get(k) is not None}}
        checkpoints.save_checkpoint(self.path(BEST_POLICY_FILE),
                                    {**self.policy_file(), "evaluation": dict(self.stats["best_eval"])})

    def _log(self, kind, **values):
        self.log.log(kind, self.counters["step"], updates=self.counters["updates"],
                     episodes=self.counters["episodes"], **values)


TRANSFER_GAP_FILE = "transfer_gap.json"
#: Evaluation means compared between the training step and the task's own.
TRANSFER_KEYS = ("return", "cost_of_transport", "success", "distance", "speed", "max_abs_yaw", "fallen")


def write_transfer_gap(run: Run, train_env_kwargs: Dict[str, Any]) -> Dict[str, Any]:
    """The final actor on the run's seeded evaluation episodes at --train_physics_timestep, beside its final
    evaluation at the task's own step (run.stats["last_eval"]): transfer_gap.json with both and their differences
    (the relative CoT gap is (CoT_eval - CoT_train) / CoT_train; None where a CoT is undefined).

    train_env_kwargs: `make_env` arguments of the training environments (`build.env_arguments(cfg, training=True)`).
    """
    from laelaps_dmc.learning import torchrl_env
    cfg = run.cfg
    env = torchrl_env.make_env(cfg.task, cfg.seed + 10_000, **train_env_kwargs)
    try:
        at_train = evaluate(env, run.learner.policy, cfg.eval_episodes)
    finally:
        env.close()
    at_eval = run.stats["last_eval"]
    pick = lambda r: {k: _finite(r.get(k)) for k in TRANSFER_KEYS}  # noqa: E731
    a, b = pick(at_train), pick(at_eval)
    cot_a, cot_b = a["cost_of_transport"], b["cost_of_transport"]
    out = {"step": run.counters["step"], "episodes": cfg.eval_episodes,
           "train_physics_timestep": float(cfg.train_physics_timestep),
           "eval_physics_timestep": float(run.eval_env.base_env.composer_env.task.physics_timestep),
           "at_train_physics_timestep": a, "at_eval_physics_timestep": b,
           "cost_of_transport_relative_gap": None if cot_a is None or cot_b is None else (cot_b - cot_a) / cot_a,
           "success_gap": None if a["success"] is None or b["success"] is None else b["success"] - a["success"]}
    checkpoints.write_json(run.path(TRANSFER_GAP_FILE), out)
    return out


def _finite(value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if value == value and abs(value) != float("inf") else None


def evaluate(env, policy, episodes: int) -> Dict[str, float]:
    """Deterministic episodes (the TanhNormal's tanh(mean)); the means of their episode records."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from laelaps_dmc.learning import run_log
    rows = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(episodes):
            rollout = env.rollout(max_steps=1_000_000, policy=policy, break_when_any_done=True,
                                  auto_cast_to_device=True)
            rows += run_log.episode_records(rollout.reshape(-1)[-1:])
    return {**run_log.mean_record(rows), "episodes_in_eval": len(rows)}
