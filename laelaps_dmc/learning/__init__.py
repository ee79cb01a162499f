"""The learning side: the TorchRL environment, the actor / critic factories, the learners (SAC, DroQ, CrossQ, TD3),
the run's configuration, checkpoints, the run log, policy files and the action prior. It builds on `laelaps_dmc.env`
and never imports a command module or the MJX backend (docs/architecture.md, "Layers")."""
