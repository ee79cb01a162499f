"""The paper's own stack for the sample-efficiency benchmark: Stable Baselines 3 SAC on the gymnasium id.

    pip install stable-baselines3
    MUJOCO_GL=egl python benchmarks/sb3_sac.py --logdir $HOME/bench/se/sb3_sac_seed0 --seed 0 --minutes 30

SB3 SAC with the paper's settings (lr 3e-4, buffer 1e5, batch 256, gamma 0.99, tau 0.005, learning_starts 100,
MLP 256 x 256, automatic entropy) on `laelaps_dmc/TrotEnergy-v0` (shimmy's dm_control adapter), 2 environment
processes (SubprocVecEnv) with train_freq 1 and gradient_steps 2, so one gradient step per environment step as in
`python -m laelaps_dmc.train`. It trains for `--minutes` of wall-clock (evaluations excluded) and evaluates every
`--eval_minutes` on the same 5 seeded episodes as `laelaps_dmc.train`'s evaluations (the TorchRL env reseeded with
seed + 10000), writing metrics.csv eval rows in laelaps_dmc's format. Killed, it continues from its last saved
model and replay buffer when started again.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

TASK = "trot_energy"
ENV_ID = "laelaps_dmc/TrotEnergy-v0"


def make_vec_env(n_envs: int, seed: int):
    import gymnasium
    from stable_baselines3.common.vec_env import SubprocVecEnv

    def factory(rank):
        def build():
            import laelaps_dmc  # noqa: F401  (registers the gymnasium ids in the worker)
            env = gymnasium.make(ENV_ID)
            env.reset(seed=seed * 100 + rank)
            return env
        return build
    return SubprocVecEnv([factory(i) for i in range(n_envs)])


def evaluate(model, seed: int, episodes: int) -> dict:
    """The policy's deterministic action on laelaps_dmc.train's evaluation episodes; the episode-record means."""
    from laelaps_dmc.learning import action_prior, run_log, torchrl_env
    from tensordict.nn import TensorDictModule
    env = torchrl_env.make_env(TASK, seed + 10_000)
    env.set_seed(seed + 10_000)
    low, high = torchrl_env.physical_action_bounds(env)

    def act(observation):
        action, _ = model.predict(observation.numpy(), deterministic=True)  # metres (SB3 rescales to the Box)
        return torch.as_tensor(action_prior.to_normalized(action, low, high), dtype=torch.float32)

    policy = TensorDictModule(act, in_keys=[torchrl_env.OBSERVATION_KEY], out_keys=["action"])
    rows = []
    with torch.no_grad():
        for _ in range(episodes):
            rollout = env.rollout(max_steps=1_000_000, policy=policy, break_when_any_done=True)
            rows += run_log.episode_records(rollout.reshape(-1)[-1:])
    env.close()
    return {**run_log.mean_record(rows), "episodes_in_eval": len(rows)}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--logdir", required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--eval_minutes", type=float, default=3.0)
    parser.add_argument("--eval_episodes", type=int, default=5)
    parser.add_argument("--n_envs", type=int, default=2)
    args = parser.parse_args()
    from stable_baselines3 import SAC
    from laelaps_dmc.learning import run_log

    os.makedirs(args.logdir, exist_ok=True)
    model_path, buffer_path = os.path.join(args.logdir, "sb3_model.zip"), os.path.join(args.logdir, "sb3_buffer.pkl")
    state_path = os.path.join(args.logdir, "sb3_state.npy")
    env = make_vec_env(args.n_envs, args.seed)
    torch.set_num_threads(1)
    if os.path.exists(model_path):
        model = SAC.load(model_path, env=env)
        model.load_replay_buffer(buffer_path)
        train_seconds = float(np.load(state_path))
    else:
        model = SAC("MlpPolicy", env, learning_rate=3e-4, buffer_size=100_000, batch_size=256, gamma=0.99,
                    tau=0.005, learning_starts=100, train_freq=1, gradient_steps=args.n_envs,
                    policy_kwargs={"net_arch": [256, 256]}, seed=args.seed, verbose=0)
        train_seconds = 0.0
    columns = run_log.csv_columns(())
    resume_step = int(model.num_timesteps) if os.path.exists(model_path) else None
    log = run_log.MetricsLog(args.logdir, columns, resume_step=resume_step)
    budget, chunk = 60 * args.minutes, 60 * args.eval_minutes
    while train_seconds < budget - 1e-6:
        t0 = time.perf_counter()
        target = min(budget, (train_seconds // chunk + 1) * chunk)
        while train_seconds + (time.perf_counter() - t0) < target:
            model.learn(total_timesteps=20 * args.n_envs, reset_num_timesteps=False)
        train_seconds += time.perf_counter() - t0
        result = evaluate(model, args.seed, args.eval_episodes)
        log.log("eval", model.num_timesteps, train_seconds=train_seconds, **result)
        model.save(model_path)
        model.save_replay_buffer(buffer_path)
        np.save(state_path, train_seconds)
        print(f"step {model.num_timesteps}, {train_seconds / 60:.1f} min: {result}", flush=True)
    log.close()
    env.close()


if __name__ == "__main__":
    main()
