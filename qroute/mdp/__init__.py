"""The decision problem a layout poses: the environment (moves, rewards, slip, hazards), the
precision rules (float32 or float64 Q-values, ``precision``) and the exact solvers every judgement
rests on (shortest distances, value iteration, policy evaluation)."""
