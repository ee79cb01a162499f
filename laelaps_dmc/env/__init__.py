"""The dm_control environment a user loads: the Laelaps II Entity, the arenas, the Task (reward, termination,
observations, the multi-rate timestep), the metric schema and the suite. It builds on `laelaps_dmc.control` and
never imports torch or the learning side (docs/architecture.md, "Layers"). The public entry is `laelaps_dmc.suite`."""
