"""Leg kinematics of Laelaps II in the leg's operational space, through the knee parallelogram.

Operational space (paper Fig. 3): the toe point (x, y) relative to the hip axis, x forward, y up, in metres, in the
trunk frame. Joint space: the hip angle q_hip and the knee-arm angle q_arm [rad], both about the lateral +y axis of
the MuJoCo model (a positive angle swings a downward link backward). Because the knee drive is a parallelogram, q_arm
is the tibia's absolute angle and the relative knee angle is q_C = q_arm - q_hip.

    x = -L1 sin(q_hip) - L2 sin(q_arm)
    y = -L1 cos(q_hip) - L2 cos(q_arm)

with the femur L1 = 0.25 m and the knee-to-toe virtual leg L2 = 0.35 m (docs/sources.md, Leg geometry; the model's
toe site sits at 0.35 m from the knee along the tibia axis with the ankle on its stop).
"""

from __future__ import annotations

import numpy as np

L1 = 0.25  #: femur, hip to knee [m]
L2 = 0.35  #: virtual leg, knee to toe [m]

#: Relative knee angle range used by the IK [rad]: away from the straight-leg singularity (q_C = 0) and inside the
#: knee's joint range [0, 1.57] and the parallelogram's singularities at -45 and +135 degrees.
KNEE_RANGE = (0.15, 1.50)


def reach_limits(l1: float = L1, l2: float = L2, knee_range=KNEE_RANGE):
    """(r_min, r_max): the hip-to-toe distance range [m] of the IK workspace (an annulus about the hip)."""
    r = lambda qc: np.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * np.cos(qc))
    return float(r(knee_range[1])), float(r(knee_range[0]))


def forward(q_hip, q_arm, l1: float = L1, l2: float = L2):
    """Toe (x, y) [m] in the hip frame from hip and arm angles [rad]; broadcasts over arrays."""
    q_hip = np.asarray(q_hip, float)
    q_arm = np.asarray(q_arm, float)
    return -l1 * np.sin(q_hip) - l2 * np.sin(q_arm), -l1 * np.cos(q_hip) - l2 * np.cos(q_arm)


def project_to_workspace(x, y, l1: float = L1, l2: float = L2, knee_range=KNEE_RANGE):
    """Projects toe targets onto the reachable annulus r_min <= |(x, y)| <= r_max along the ray from the hip.

    Returns (x, y, clipped) where `clipped` is a boolean array marking the projected targets. The projection keeps
    the direction from the hip (hence the leg's angle) and moves the target radially, which is the nearest point of
    the annulus.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    r_min, r_max = reach_limits(l1, l2, knee_range)
    r = np.hypot(x, y)
    r_safe = np.where(r > 0, r, 1.0)
    r_clipped = np.clip(r, r_min, r_max)
    clipped = (r < r_min) | (r > r_max)
    scale = np.where(r > 0, r_clipped / r_safe, 1.0)
    # A target exactly at the hip has no direction: put it straight down.
    x_out = np.where(r > 0, x * scale, 0.0)
    y_out = np.where(r > 0, y * scale, -r_min)
    return x_out, y_out, clipped


def inverse(x, y, l1: float = L1, l2: float = L2, knee_range=KNEE_RANGE):
    """Hip and arm angles [rad] that put the toe at (x, y) [m] with the knee pointing forward (q_C > 0).

    Targets outside the workspace are first projected onto it (`project_to_workspace`), so the result is never NaN.
    Returns (q_hip, q_arm, clipped).
    """
    x, y, clipped = project_to_workspace(x, y, l1, l2, knee_range)
    cos_qc = np.clip((x**2 + y**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    q_c = np.arccos(cos_qc)
    # Angle of the hip->toe vector from the downward vertical, positive backward (like the joint angles).
    beta = np.arctan2(-x, -y)
    q_hip = beta - np.arctan2(l2 * np.sin(q_c), l1 + l2 * cos_qc)
    return q_hip, q_hip + q_c, clipped


def joint_velocities(q_hip, q_arm, xdot, ydot, l1: float = L1, l2: float = L2):
    """Joint rates [rad/s] that move the toe at (xdot, ydot) [m/s]: qdot = J^-1 v with J = d(x, y)/d(q_hip, q_arm).

    J = [[-L1 cos q_hip, -L2 cos q_arm], [L1 sin q_hip, L2 sin q_arm]], det J = -L1 L2 sin(q_arm - q_hip), which is
    bounded away from 0 by `KNEE_RANGE`.
    """
    j11, j12 = -l1 * np.cos(q_hip), -l2 * np.cos(q_arm)
    j21, j22 = l1 * np.sin(q_hip), l2 * np.sin(q_arm)
    det = j11 * j22 - j12 * j21
    return (j22 * xdot - j12 * ydot) / det, (-j21 * xdot + j11 * ydot) / det
