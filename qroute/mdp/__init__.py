"""The decision problem a layout poses: the environment (moves, rewards, slip, hazards, the
float32 rules) and the exact solvers every judgement rests on (shortest distances, value
iteration, policy evaluation)."""
