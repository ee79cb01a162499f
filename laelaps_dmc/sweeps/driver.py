"""Ray Tune: the trials as a grid search over their names, with a live CLIReporter table and results.csv rewritten
as trials finish.

Ray (`pip install -e .[sweep]`) starts locally with one CPU per CPU core of this machine and no dashboard; each
trial reserves --cpus_per_trial CPUs (and uses that many torch threads). With --address, every node needs this
package installed and DIR on a shared file system. Tune's experiment records go to DIR/ray_results and are not read
again: the trial directories are the sweep's state (`state`). Ray is imported inside the functions only, so the
rest of the sweep works without it.
"""

from __future__ import annotations

import os
import time
from typing import Any, Dict, List, Optional, Sequence

from laelaps_dmc.sweeps import results, state, trial as trial_lib  # `trial` is a Tune callback argument


def local_cpus() -> int:
    """CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def tune_api():
    """(report, RunConfig, FailureConfig) of the installed Ray: Tune's own since Ray 2.41, Ray Train's before (in
    Ray 2.9-2.40 `tune.report` only raises a DeprecationWarning)."""
    from ray import tune
    if hasattr(tune, "RunConfig"):
        return tune.report, tune.RunConfig, tune.FailureConfig
    from ray import train
    return train.report, train.RunConfig, train.FailureConfig


def tune_trainable(config: Dict[str, Any], specs: Dict[str, Dict[str, Any]]) -> None:
    """The Ray Tune function trainable: the trial named config["trial"], its progress reported to Tune."""
    report, _, _ = tune_api()
    trial_lib.run_trial(specs[config["trial"]], report)


def _results_callback(logdir: str):
    from ray import tune

    class ResultsCallback(tune.Callback):
        """Rewrites results.csv whenever a trial finishes (its evaluation.json is then on disk)."""

        def on_trial_complete(self, iteration, trials, trial, **info):
            results.write_results(logdir)

    return ResultsCallback()


def run_tune(specs: Sequence[Dict[str, Any]], logdir: str, cpus_per_trial: int, max_failures: int,
             address: Optional[str]) -> List[tuple]:
    """Runs the trials on Ray Tune with a live CLIReporter table; returns (trial name, error) of the failed ones."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # Tune's newer console output ignores the CLIReporter
    # A stopping Ray worker SIGKILLs its direct children; ours get a signal (PR_SET_PDEATHSIG) and checkpoint first.
    # Only for the local Ray this starts: a cluster's workers have the settings they were started with.
    os.environ.setdefault("RAY_kill_child_processes_on_worker_exit", "0")
    import logging
    import ray
    from ray import tune
    if address:
        ray.init(address=address, logging_level=logging.WARNING)
    else:
        ray.init(num_cpus=local_cpus(), include_dashboard=False, logging_level=logging.WARNING,
                 object_store_memory=100 * 1024 ** 2)  # the trials exchange no data through the object store
    try:
        # The trainable is this module's, never __main__'s (`python -m laelaps_dmc.sweep` runs the command as
        # __main__), so Ray's workers import it by its module path rather than unpickle it.
        _, run_config, failure_config = tune_api()
        by_name = {s["name"]: s for s in specs}
        trainable = tune.with_resources(tune.with_parameters(tune_trainable, specs=by_name),
                                        {"cpu": cpus_per_trial})
        reporter = tune.CLIReporter(
            metric_columns={"phase": "phase", "step": "step", "episodes": "episodes", "ep_return": "return",
                            "ep_distance": "dist m", "ep_cot": "CoT", "train_seconds": "train s", "cot": "final CoT",
                            "success": "success"},
            parameter_columns=[], max_progress_rows=max(20, len(specs)), max_column_length=48,
            max_report_frequency=30)
        tuner = tune.Tuner(
            trainable, param_space={"trial": tune.grid_search(list(by_name))},
            tune_config=tune.TuneConfig(trial_name_creator=lambda t: t.config["trial"],
                                        trial_dirname_creator=lambda t: t.config["trial"]),
            run_config=run_config(
                name=time.strftime("sweep_%Y%m%dT%H%M%SZ", time.gmtime()),
                storage_path=os.path.abspath(os.path.join(logdir, state.RAY_DIR)), progress_reporter=reporter,
                verbose=1, failure_config=failure_config(max_failures=max_failures),
                callbacks=[_results_callback(logdir)]))
        grid = tuner.fit()
        return [(r.config["trial"], r.error) for r in grid if r.error is not None]
    finally:
        ray.shutdown()
