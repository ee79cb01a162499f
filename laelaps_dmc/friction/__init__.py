"""Drivetrain friction identification (paper section 2.2, eqs. 1-2), one concept per module: `measurements` (the
constant-velocity samples of an actuation unit, their CSV file and eq. (1), T = K_T i_m n), `fit` (eq. (2),
tau = f1 qdot + f2 sign(qdot), fitted by linear least squares), `params` (the fit as the drivetrain JSON the model
loads), `plots` (the paper's Fig. 2), `stand` (the MuJoCo test stand: the robot hung in the air, one joint driven)
and `experiment` (the constant-velocity experiment on that stand, giving samples as the CSV would hold them). The
command is `python -m laelaps_dmc.identify_friction`, which also re-exports these names.
"""
