"""The learner interface between the training loop and an algorithm: build, update, state, policy export.

`laelaps_dmc.train` owns collection, replay, checkpoints, resume and logging and names no algorithm; it asks
`make_learner(config, env, device)` for a learner with:

    learner.policy             the exploration policy the collector runs (a TensorDictModule on "observation")
    learner.update(batch)      one gradient step on a replay minibatch -> {log key: tensor} (a subset of LOG_KEYS)
    learner.LOG_KEYS           the keys `update` may return (the training CSV's learner columns)
    learner.state_dict()       everything to resume (networks, targets, optimisers, entropy coefficient)
    learner.load_state_dict(s)
    learner.actor_mlp()        the deterministic actor's MLP (obs -> 2 * action_dim: loc, scale) for policy.pt

`LEARNERS` maps `LearnerConfig.algo` names to learner classes.
"""

from __future__ import annotations

from typing import Dict

import torch

from laelaps_dmc.learning import agent as agent_lib
from laelaps_dmc.learning.config import LearnerConfig


def _target_entropy(config: LearnerConfig):
    """The configured target entropy, or TorchRL's "auto" (-dim(action), as SB3) when None."""
    return "auto" if config.target_entropy is None else float(config.target_entropy)


def _shrink_last_layer(mlp: torch.nn.Module, scale: float, std: float = 0.0) -> None:
    """Scales the last Linear's weights by `scale` and zeroes its loc biases: the untrained loc is ~0, i.e.
    tanh(loc) ~ 0, which the action prior maps to the prior gait. The scale biases start where the extractor's
    mapping gives `std` (0: at 0, the extractor's own 1.0)."""
    last = [m for m in mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
    n = last.out_features // 2
    with torch.no_grad():
        last.weight.mul_(scale)
        last.bias.zero_()
        if std:
            last.bias[n:] = _scale_bias(std)


def _scale_bias(std: float) -> float:
    """The pre-mapping value x at which the actor's scale mapping (agent_lib.SCALE_MAPPING) gives `std`."""
    mapping = agent_lib.NormalParamExtractor(scale_mapping=agent_lib.SCALE_MAPPING, scale_lb=agent_lib.SCALE_LB)
    lo, hi = -30.0, 30.0  # the mapping is increasing: bisection
    for _ in range(80):
        mid = (lo + hi) / 2
        if mapping(torch.tensor([0.0, mid]))[1].item() < std:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


class SACLearner:
    """Soft Actor-Critic (Haarnoja et al. 2019) with TorchRL's SACLoss, as the paper trains it (SB3's settings).

    Two critics with target copies (SoftUpdate(tau)), automatic entropy coefficient, Adam for actor, critics and
    log(alpha); the three losses are summed and stepped together.
    """

    LOG_KEYS = ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")
    #: Settings this algorithm changes from LearnerConfig's (the paper's SAC) unless given explicitly.
    DEFAULTS: Dict[str, object] = {}
    #: Critic layout: (norm, uses dropout).
    CRITIC_NORM = None

    def __init__(self, config: LearnerConfig, env, device="cpu"):
        self.config = config
        self.device = torch.device(device)
        self.actor, self.qvalue = agent_lib.make_agent(
            env, config.hidden_sizes, config.activation, self.device, critic_hidden_sizes=config.critic_hidden_sizes,
            norm=self.CRITIC_NORM, dropout=config.dropout or None, batch_renorm_momentum=config.batch_renorm_momentum,
            batch_renorm_warmup=config.batch_renorm_warmup)
        if config.actor_init_scale != 1.0:
            _shrink_last_layer(self.actor_mlp(), config.actor_init_scale, config.actor_init_std)
        self.loss, self.target_updater = self._make_loss()
        self.loss = self.loss.to(self.device)
        self.optimizers = agent_lib.make_optimizers(self.loss, lr=config.lr, betas=(config.adam_beta1, 0.999),
                                                    actor_lr=config.actor_lr or None)
        self.updates = 0
        if config.prior_weight:
            self.LOG_KEYS = (*type(self).LOG_KEYS, "loss_prior")

    def _make_loss(self):
        c = self.config
        return agent_lib.make_loss(self.actor, self.qvalue, gamma=c.gamma, tau=c.tau, alpha_init=c.alpha_init,
                                   target_entropy=_target_entropy(c))

    @property
    def policy(self):
        return self.actor

    def prior_loss(self, batch, loss_actor: torch.Tensor, mean_log_prob: torch.Tensor) -> torch.Tensor:
        """prior_weight * |E[Q]| * E_s[mean_i u_i(s)^2], u = tanh(loc): the deterministic normalised action's squared
        distance from the action prior (0 in these coordinates), as TD3+BC weighs its behaviour-cloning term.

        E[Q] is read off the actor loss, E[alpha log pi - min Q], so no extra critic pass is needed. The actor
        module's parameters are the loss's, so the gradient reaches the trained actor.
        """
        mean_q = (self.loss.log_alpha.exp() * mean_log_prob - loss_actor).detach()
        loc = self.actor_mlp()(batch[agent_lib.OBSERVATION_KEY]).chunk(2, dim=-1)[0]
        return self.config.prior_weight * mean_q.abs() * torch.tanh(loc).pow(2).mean()

    def update(self, batch) -> Dict[str, torch.Tensor]:
        batch = batch.to(self.device)
        out = dict(self.loss(batch).items())
        if self.updates < self.config.actor_warmup_updates:  # critics only: the actor has no grad, Adam skips it
            total = out["loss_qvalue"]
        else:
            total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
            if self.config.prior_weight:
                out["loss_prior"] = self.prior_loss(batch, out["loss_actor"], -out["entropy"])
                total = total + out["loss_prior"]
        for opt in self.optimizers.values():
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt in self.optimizers.values():
            opt.step()
        self.target_updater.step()
        self.updates += 1
        return {k: out[k].detach() for k in self.LOG_KEYS if k in out}

    def state_dict(self) -> dict:
        return {"loss": self.loss.state_dict(), "updates": self.updates,
                "optimizers": {name: opt.state_dict() for name, opt in self.optimizers.items()}}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        for name, opt in self.optimizers.items():
            opt.load_state_dict(state["optimizers"][name])
        self.updates = int(state.get("updates", 0))

    def actor_mlp(self) -> torch.nn.Module:
        # ProbabilisticActor -> TensorDictModule -> Sequential(MLP, NormalParamExtractor): the MLP.
        return self.actor.module[0].module[0]

    def describe(self) -> dict:
        """Plain data for config.json: what this learner is beyond its hyper-parameters."""
        return {"algorithm": "SAC (torchrl SACLoss v2)", "num_qvalue_nets": 2, "loss_function": "l2",
                "optimizer": "Adam"}


class DroQLearner(SACLearner):
    """DroQ (Hiraoka et al. 2022): SAC whose critics have dropout and LayerNorm, run at an update-to-data ratio > 1.

    The small dropout ensemble keeps the critics' overestimation in check at high UTD, with target networks as in
    SAC. The paper uses UTD 20; on these CPUs an update costs more than an environment step at that ratio, so the
    default is lower (the sample-efficiency benchmark measures it).
    """

    DEFAULTS = {"dropout": 0.01, "utd_ratio": 5.0}
    CRITIC_NORM = "layer"

    def describe(self) -> dict:
        return {**super().describe(), "algorithm": "DroQ (SAC, dropout + LayerNorm critics)"}


class CrossQLearner(SACLearner):
    """CrossQ (Bhatt et al., ICLR 2024): BatchRenorm critics, no target networks, delayed actor updates.

    Current and next state-actions pass through the critics together, so the batch statistics match; Adam with
    beta1 = 0.5 and lr 1e-3 as in the paper. The paper's 2048-wide critics cost ~0.4 s per update on these CPUs; the
    default width is sized by measurement (BUILD_NOTES.md, "Learners").
    """

    DEFAULTS = {"policy_delay": 3, "adam_beta1": 0.5, "lr": 1e-3, "critic_hidden_sizes": (512, 512)}
    CRITIC_NORM = "batch_renorm"

    def _make_loss(self):
        c = self.config
        loss = agent_lib.make_crossq_loss(self.actor, self.qvalue, gamma=c.gamma, alpha_init=c.alpha_init,
                                          target_entropy=_target_entropy(c))
        return loss, None

    def update(self, batch) -> Dict[str, torch.Tensor]:
        batch = batch.to(self.device)
        loss_q, _ = self.loss.qvalue_loss(batch)
        self._step(("critic",), loss_q)
        out = {"loss_qvalue": loss_q.detach()}
        self.updates += 1
        if self.updates % self.config.policy_delay == 0 and self.updates > self.config.actor_warmup_updates:
            loss_actor, meta = self.loss.actor_loss(batch)
            loss_alpha = self.loss.alpha_loss(log_prob=meta["log_prob"], tensordict=batch)
            total = loss_actor + loss_alpha
            if self.config.prior_weight:
                loss_prior = self.prior_loss(batch, loss_actor, meta["log_prob"].mean())
                total = total + loss_prior
                out["loss_prior"] = loss_prior.detach()
            self._step(("actor", "alpha"), total)
            out.update(loss_actor=loss_actor.detach(), loss_alpha=loss_alpha.detach(),
                       entropy=-meta["log_prob"].detach().mean())
        out["alpha"] = self.loss.log_alpha.detach().exp()
        return out  # actor and entropy keys only on the steps that update the actor

    def _step(self, names, loss):
        for name in names:
            self.optimizers[name].zero_grad(set_to_none=True)
        loss.backward()
        for name in names:
            self.optimizers[name].step()

    def describe(self) -> dict:
        return {**super().describe(), "algorithm": "CrossQ (torchrl CrossQLoss, BatchRenorm1d critics, no targets)"}


LEARNERS = {"sac": SACLearner, "droq": DroQLearner, "crossq": CrossQLearner}


def make_learner(config: LearnerConfig, env, device="cpu"):
    """The learner of `config.algo` for a TorchRL env with a flat "observation" and a Bounded action."""
    try:
        cls = LEARNERS[config.algo]
    except KeyError:
        raise ValueError(f"unknown algo {config.algo!r}; valid: {sorted(LEARNERS)}") from None
    return cls(config, env, device)
