"""The learner interface between the training loop and an algorithm: build, update, state, policy export.

`laelaps_dmc.train` owns collection, replay, checkpoints, resume and logging and names no algorithm; it asks
`make_learner(config, env, device)` for a learner with:

    learner.policy             the exploration policy the collector runs (a TensorDictModule on "observation")
    learner.update(batch)      one gradient step on a replay minibatch -> {log key: float}
    learner.LOG_KEYS           the keys `update` returns (the training CSV's learner columns)
    learner.state_dict()       everything to resume (networks, targets, optimisers, entropy coefficient)
    learner.load_state_dict(s)
    learner.actor_mlp()        the deterministic actor's MLP (obs -> 2 * action_dim: loc, scale) for policy.pt

`LEARNERS` maps `LearnerConfig.algo` names to learner classes.
"""

from __future__ import annotations

from typing import Dict

import torch

from laelaps_dmc import agent as agent_lib
from laelaps_dmc.config import LearnerConfig


class SACLearner:
    """Soft Actor-Critic (Haarnoja et al. 2019) with TorchRL's SACLoss, as the paper trains it (SB3's settings).

    Two critics with target copies (SoftUpdate(tau)), automatic entropy coefficient, Adam for actor, critics and
    log(alpha); the three losses are summed and stepped together.
    """

    LOG_KEYS = ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")

    def __init__(self, config: LearnerConfig, env, device="cpu"):
        self.config = config
        self.device = torch.device(device)
        self.actor, self.qvalue = agent_lib.make_agent(env, config.hidden_sizes, config.activation, self.device)
        self.loss, self.target_updater = agent_lib.make_loss(
            self.actor, self.qvalue, gamma=config.gamma, tau=config.tau, alpha_init=config.alpha_init,
            target_entropy=config.target_entropy)
        self.loss = self.loss.to(self.device)
        self.optimizers = agent_lib.make_optimizers(self.loss, lr=config.lr)

    @property
    def policy(self):
        return self.actor

    def update(self, batch) -> Dict[str, torch.Tensor]:
        out = self.loss(batch.to(self.device))
        total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
        for opt in self.optimizers.values():
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt in self.optimizers.values():
            opt.step()
        self.target_updater.step()
        return {k: out[k].detach() for k in self.LOG_KEYS}

    def state_dict(self) -> dict:
        return {"loss": self.loss.state_dict(),
                "optimizers": {name: opt.state_dict() for name, opt in self.optimizers.items()}}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        for name, opt in self.optimizers.items():
            opt.load_state_dict(state["optimizers"][name])

    def actor_mlp(self) -> torch.nn.Module:
        # ProbabilisticActor -> TensorDictModule -> Sequential(MLP, NormalParamExtractor): the MLP.
        return self.actor.module[0].module[0]

    def describe(self) -> dict:
        """Plain data for config.json: what this learner is beyond its hyper-parameters."""
        return {"algorithm": "SAC (torchrl SACLoss v2)", "num_qvalue_nets": 2, "loss_function": "l2",
                "optimizer": "Adam"}


LEARNERS = {"sac": SACLearner}


def make_learner(config: LearnerConfig, env, device="cpu"):
    """The learner of `config.algo` for a TorchRL env with a flat "observation" and a Bounded action."""
    try:
        cls = LEARNERS[config.algo]
    except KeyError:
        raise ValueError(f"unknown algo {config.algo!r}; valid: {sorted(LEARNERS)}") from None
    return cls(config, env, device)
