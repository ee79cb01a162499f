"""The legs and actuators in the order of the paper's action vector (eq. 10): the naming every layer shares."""

#: Leg names, in the order of the paper's action vector (eq. 10): right front, right hind, left front, left hind.
LEGS = ("RF", "RH", "LF", "LH")
#: Joint type of each actuator, in actuator order (per leg: hip, then knee).
ACTUATOR_JOINT_TYPES = ("hip", "knee") * len(LEGS)
