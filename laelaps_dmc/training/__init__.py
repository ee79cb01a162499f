"""The pieces of `python -m laelaps_dmc.train`, one concept per module. The command itself stays
`laelaps_dmc/train.py` (its docstring is the --help text), which re-exports the names its callers use.

    flags    the command line: one flag per RunConfig / LearnerConfig field -> (RunConfig, explicit field names)
    logdir   the files under --logdir, --resume checked against what is there, config.json's provenance
    best     --keep_best: how good an evaluation is, and whether it beats the best so far
    run      `Run`: the state a checkpoint holds, evaluations, and the writing of checkpoint.pt / policy.pt / rows
    build    a RunConfig -> the eval env, learner, replay buffer, log and `Run`; the training collector
    loop     `train`: collect, store, learn, evaluate and checkpoint until --total_steps, the time limit or a signal

A commands-layer package (tests/test_layers.py): `build` imports the MJX collector for --backend mjx.
"""
