# One piece of a piecewise-constant-jerk trajectory (model (18) with j constant on the piece).
float64 duration            # s
float64[] jerk              # m/s^3, one per axis
