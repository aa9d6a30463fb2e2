"""Human motion to the G1: targets, mink IK, smoothing, kinematics, quality, batch runs."""
