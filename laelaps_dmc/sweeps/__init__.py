"""The parts of `python -m laelaps_dmc.sweep`, the training campaigns on Ray Tune, one concept per module: `specs`
(the grid: trial names, each trial's train flags and configuration), `state` (the sweep directory's layout and what
a trial directory records: its evaluation, whether it is complete), `live` (a running trial's progress for Tune's
live table), `results` (results.csv and the results table), `trial` (one trial: the training child process, its
lock on the trial directory and its final evaluation) and `driver` (Ray Tune: the trainable, the run, its
callbacks). Only `driver` imports Ray, and only inside its functions. The command itself (flags, checks of their
values, `run`) is `laelaps_dmc/sweep.py`, which also re-exports the public names of these modules.
"""
