"""Progress reports from long phases of work, for a caller that wants to show them.

The core modules never draw anything: a phase that may take long calls a ``progress`` callback
with a ``ProgressReport`` from time to time, and the CLI decides how to show it.

Protocol:
- ``phase`` names the work: ``"planning"`` (the exact shortest-route search before training),
  ``"training"`` (Q-learning or SARSA episodes), ``"value-iteration"`` (sweeps of exact value
  iteration or policy evaluation) and ``"checking"`` (judging the learned routes after training).
- ``done`` counts what is finished in that phase: goals searched (planning, checking), episodes
  (training) or sweeps (value-iteration). It never goes down within one phase.
- ``total`` is what ``done`` will reach when the phase ends, or None when that is not known in
  advance (value iteration runs until its values settle). Training's total is the episode budget,
  and training may stop before it (converged): the phase then simply ends.
- ``chunk`` (training only) is the convergence summary of a chunk of episodes (a twelfth of the
  budget) when one has just ended; in between, training reports with ``chunk`` None at least
  every ``REPORT_SECONDS`` while episodes run.
- Calls come between pieces of work, never inside numpy's inner loops: each batch of goals that
  scipy searches (``exact.SEARCH_BATCH``), each chunk of episodes and every ``REPORT_SECONDS``
  between, every ``SWEEPS_PER_REPORT`` sweeps. Short phases may make no call at all. Phases come
  in the order planning, training (or value-iteration), checking; a check under slip reports
  value-iteration sweeps before its own end.
- Value iteration and policy evaluation that settle by their sweeps (no value moved more than the
  tolerance) simply end; otherwise they end with one call whose ``done == total`` and whose
  ``ended`` says what ended them: "solved"
  (a direct sparse solve, or policy iteration to a stable policy) or "sweep cap" (``exact.SWEEP_CAP``
  sweeps without settling: the values are the last sweep's). No other call has ``ended``.
- The callback must not raise, except to stop the work (KeyboardInterrupt).
"""

from __future__ import annotations

from dataclasses import dataclass

PHASES = ("planning", "training", "value-iteration", "checking")
SWEEPS_PER_REPORT = 1000
REPORT_SECONDS = 0.25  # training reports at least this often, between chunks


@dataclass
class Chunk:
    """What a run of episodes did, for the convergence summary."""

    first: int
    last: int
    td_error: float  # the largest |TD error| measured (every 4th episode and the chunk's last)
    policy_changed: float  # share of (location, goal) greedy moves that changed in the chunk
    optimal_share: float | None = None  # share of trained pairs already good by check's yardstick
    # (a shortest route; optimal under slip; SARSA: arriving); None where only a sample is measured
    # (qroute.learning.curve)


@dataclass
class ProgressReport:
    done: int
    total: int | None
    chunk: Chunk | None = None
    phase: str = "training"
    unit: str | None = None  # what ``done`` counts, when the phase's name does not say it (e.g. "shards")
    ended: str | None = None  # value-iteration's last call: "settled", "solved" or "sweep cap"

    @property
    def episode(self) -> int:
        """``done`` under its training name (episodes run)."""
        return self.done

    @property
    def budget(self) -> int | None:
        """``total`` under its training name (the episode budget)."""
        return self.total
