"""Counter-based random numbers: the same draw for the same key, whatever else is drawn.

A training's per-goal random choices (which non-greedy move an exploring robot tries, SARSA's next
action a') must not depend on which other goals are trained with it, nor in which order, so that a
goal learns the same Q-values alone, in a shard, or with every other goal. Each draw is therefore
a hash of its key (seed, stream, episode, robot, move, goal) rather than the next number of a
shared generator: splitmix64's finaliser, vectorised with numpy over moves x goals.
"""

from __future__ import annotations

import numpy as np

_MASK = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15
_MIX1 = 0xBF58476D1CE4E5B9
_MIX2 = 0x94D049BB133111EB
_STEP_MOVE = np.uint64(0xD1B54A32D192ED03)
_STEP_GOAL = np.uint64(_GOLDEN)

# Streams: one per kind of draw, so that no two kinds share a number.
EXPLORE, NEXT_EXPLORES, NEXT_PICK, NEXT_GUMBEL = 1, 2, 3, 4
CURVE = 5  # which goals a learning curve's optimal share is measured on (qroute.learning.curve)


def _mix_int(x: int) -> int:
    x &= _MASK
    x = ((x ^ (x >> 30)) * _MIX1) & _MASK
    x = ((x ^ (x >> 27)) * _MIX2) & _MASK
    return x ^ (x >> 31)


def _mix(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser on uint64 arrays (wrapping arithmetic), in place."""
    x ^= x >> np.uint64(30)
    x *= np.uint64(_MIX1)
    x ^= x >> np.uint64(27)
    x *= np.uint64(_MIX2)
    x ^= x >> np.uint64(31)
    return x


def key(*parts: int) -> int:
    """One 64-bit key from small non-negative integers (seed, stream, episode, ...)."""
    h = 0
    for part in parts:
        h = _mix_int(h + _GOLDEN + int(part))
    return h


def uniforms(base: int, moves: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Uniform floats in (0, 1), (len(moves), len(goals)): one per (move, goal) for the key ``base``.

    ``goals`` are layout location ids (not Q columns), so a goal draws the same numbers in any shard."""
    with np.errstate(over="ignore"):
        goal_part = _mix(np.uint64(base) + np.asarray(goals, dtype=np.uint64) * _STEP_GOAL)
        move_part = np.asarray(moves, dtype=np.uint64) * _STEP_MOVE
        h = _mix(move_part[:, None] + goal_part[None, :])
    return ((h >> np.uint64(11)).astype(np.float64) + 0.5) * (1.0 / (1 << 53))
