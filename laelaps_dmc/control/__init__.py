"""The robot's control stack, the paper's eqs. (1)-(6): the half-ellipse planner, leg kinematics, the PV law, the
drivetrain table and the energy meter. Plain numpy: it imports neither dm_control, MuJoCo nor torch, and nothing
else of this package (docs/architecture.md, "Layers")."""
