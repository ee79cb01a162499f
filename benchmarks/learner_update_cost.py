"""Seconds per gradient step of each learner against critic width, on this CPU (size CrossQ's critic).

    MUJOCO_GL=egl python benchmarks/learner_update_cost.py --widths 256,512,1024,2048 --threads 1

One update on a batch of 256 random transitions of the trot_energy observation / action shapes (the cost does not
depend on the values). CrossQ's reference critic is 2 x 2048 wide. Not a test: the numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import torch  # noqa: E402
from tensordict import TensorDict  # noqa: E402

from laelaps_dmc.learning import learners, torchrl_env  # noqa: E402
from laelaps_dmc.config import LearnerConfig  # noqa: E402


def batch(n: int, obs_dim: int = 90, action_dim: int = 12) -> TensorDict:
    return TensorDict({"observation": torch.randn(n, obs_dim), "action": torch.rand(n, action_dim) * 2 - 1,
                       "next": {"observation": torch.randn(n, obs_dim), "reward": torch.randn(n, 1),
                                "done": torch.zeros(n, 1, dtype=torch.bool),
                                "terminated": torch.zeros(n, 1, dtype=torch.bool),
                                "truncated": torch.zeros(n, 1, dtype=torch.bool)}}, batch_size=[n])


def seconds_per_update(algo: str, width: int, env, repeats: int) -> float:
    defaults = dict(learners.LEARNERS[algo].DEFAULTS)
    defaults["critic_hidden_sizes"] = (width, width)
    learner = learners.make_learner(LearnerConfig(algo=algo, **{k: v for k, v in defaults.items()
                                                               if k != "utd_ratio"}), env)
    data = batch(256)
    for _ in range(3):  # warm-up
        learner.update(data)
    t0 = time.perf_counter()
    for _ in range(repeats):
        learner.update(data)
    return (time.perf_counter() - t0) / repeats


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--widths", default="256,512,1024,2048")
    parser.add_argument("--algos", default="sac,crossq,droq")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    env = torchrl_env.make_env("trot_energy", 0)
    print(f"torch threads {args.threads}, batch 256; ms per update (critic width x 2 layers)")
    print("| algo | " + " | ".join(args.widths.split(",")) + " |")
    print("|---|" + "---|" * len(args.widths.split(",")))
    for algo in args.algos.split(","):
        times = [seconds_per_update(algo, int(w), env, args.repeats) for w in args.widths.split(",")]
        print(f"| {algo} | " + " | ".join(f"{1000 * t:.1f}" for t in times) + " |", flush=True)


if __name__ == "__main__":
    main()
