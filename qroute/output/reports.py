"""The reports commands print, as text lines or JSON-ready dicts: what a training did, how a
model checks, what simulated trips did. The command line prints them; nothing here writes."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from qroute.errors import shown
from qroute.model.advice import more_episodes, retrain_command
from qroute.output.formats import json_number

if TYPE_CHECKING:
    from qroute.checking.montecarlo import TripStats
    from qroute.checking.optimality import CheckReport
    from qroute.layouts.layout import Layout
    from qroute.learning.cluster import ClusterTraining
    from qroute.learning.plan import Plan
    from qroute.model.trained import Model


def plural(count: int, word: str) -> str:
    return f"{count:,} {word}" if count == 1 else f"{count:,} {word}s"


def floored_percent(fraction: float) -> float:
    """A share in percent, rounded down to a tenth: 2255 of 2256 is 99.9%, not 100.0%."""
    return math.floor(1000 * fraction) / 10


# ----------------------------------------------------------------------------------------------
# train


def announcement(layout: Layout, plan: Plan) -> str:
    """The line train prints before it trains."""
    return (
        f"training '{layout.name}': {plural(layout.size, 'location')}, {plural(len(plan.goals), 'goal')}, {plan.options.method}, "
        f"{plan.rewards.scheme} rewards, alpha {plan.alpha:g}, gamma {plan.rewards.gamma:.10g}"
        + (f", slip {plan.slip:g}" if plan.slip else "")
        + (f", up to {plan.budget:,} episodes" if plan.auto_stop else f", {plan.budget:,} episodes")
        + (" (then up to as many more for the goals failing check)" if _polished(plan) else "")
        + precision_note(plan)
    )


def _polished(plan: Plan) -> bool:
    from qroute.learning.polish import applies

    return applies(plan)


def precision_note(plan: Plan) -> str:
    """What the announcement says of the Q-values' precision: nothing for float32, the default."""
    if plan.rewards.precision == "float32":
        return ""
    memory = f"twice the memory of float32, about {_bytes(plan.bytes_needed)} in all"
    if plan.precision_reason is None:
        return f"; Q-values in {plan.rewards.precision} (--precision {plan.rewards.precision}), {memory}"
    return f"; Q-values in {plan.rewards.precision}, {memory} (float32 cannot tell this layout's routes apart: {plan.precision_reason})"


def _bytes(n: int) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"


def replaced_warning(replaced: dict[str, Any] | None, trained: Model, path: Path) -> str | None:
    """A warning when the model replaced was trained on another layout, else None."""
    if replaced is None or replaced.get("layout_hash") == trained.layout.content_hash:
        return None
    layout = replaced.get("layout")
    old = layout if isinstance(layout, dict) else {}
    return (
        f"the model replaced at {path} was trained on another layout, {shown(old.get('name') or replaced.get('layout_source') or '?')} "
        f"({shown(replaced.get('layout_source') or '?')}); its routes are gone"
    )


def shards_line(trained: Model, run: ClusterTraining) -> str:
    shards = trained.training["shards"]
    seconds = [s["seconds"] for s in shards]
    slowest = shards[trained.training["slowest_shard"]]
    return (
        f"{plural(run.shards, 'shard')} on {plural(run.workers, 'worker')}: {min(seconds):.2f}-{max(seconds):.2f} s each; "
        f"slowest shard: {plural(slowest['goals'], 'goal')}, {plural(slowest['episodes'], 'episode')} "
        f"({'converged' if slowest['converged'] else 'budget used'})"
    )


def training_summary(model: Model, quality: CheckReport, elapsed: float, path: Path, verbose: bool) -> list[str]:
    """What a training did, in lines for stderr: episodes and time, the convergence table, the check."""
    t = model.training
    if model.options.get("method") == "value-iteration":
        ended = "converged" if t.get("converged", True) else "stopped at its sweep cap"
        ran = f"value iteration {ended} in {plural(t.get('episodes') or 0, 'sweep')}"
    else:
        stop = "converged" if t["converged"] else "budget used"
        ran = f"{plural(t.get('episodes') or 0, 'episode')} ({stop}{polish_text(t.get('polish'))})"
    lines = [f"trained {ran} in {elapsed:.2f} s: {plural(model.layout.size, 'location')}, {plural(len(model.goals), 'goal')}"]
    history = t.get("history") or []
    if history:
        shown_chunks = history if verbose or len(history) <= 6 else history[:3] + history[-3:]
        lines.append("convergence (per chunk of episodes: largest TD error, share of greedy moves that changed):")
        for i, chunk in enumerate(shown_chunks):
            if len(shown_chunks) < len(history) and i == 3:
                lines.append("  ...")
            lines.append(
                f"  episodes {chunk['first']:>6,}-{chunk['last']:<6,} TD error {chunk['td_error']:<12.4g} "
                f"changed {100 * chunk['policy_changed']:.1f}%"
            )
    what = "an optimal policy (exact Bellman values under slip)" if quality.measure == "value" else f"a shortest route ({quality.measure})"
    kind = "optimal" if quality.measure == "value" else "shortest"
    if quality.yardstick == "arrival":
        what, kind = "a route that arrives (SARSA's yardstick: on-policy routes may keep a safe distance)", "arriving"
    lines.append(
        f"{kind} routes: {quality.optimal:,} of {quality.pairs:,} "
        f"trained pairs ({floored_percent(quality.optimal_fraction):.1f}%) follow {what}"
        + (f"; {quality.unreachable:,} pairs have no route at all" if quality.unreachable else "")
    )
    lines.append(f"model saved to {path}")
    return lines


def polish_text(polish: Any) -> str:
    """What a training record's ``polish`` says (``learning.polish``), to follow "budget used";
    empty without one."""
    if not isinstance(polish, dict):
        return ""
    if not polish.get("goals"):
        return "; every goal passed check at its end"
    more = f"{polish['episodes']:,} more for the {plural(polish['goals'], 'goal')} failing check at its end"
    if polish["goals"] == 1:
        more = f"{polish['episodes']:,} more for the 1 goal failing check at its end"
    failing = polish.get("failing") or 0
    return f", then {more}: " + (f"{failing:,} still failing" if failing else "all pass now")


def _follow(quality: CheckReport) -> str:
    if quality.yardstick == "arrival":
        return "a route that arrives"
    return "an optimal policy" if quality.measure == "value" else "a shortest route"


def undertrained_warning(quality: CheckReport, episodes: int | None) -> str | None:
    """A warning when a training of a given number of episodes left pairs off their optimum."""
    if episodes is None or quality.optimal >= quality.pairs:
        return None
    share = floored_percent(quality.optimal_fraction)
    follow = _follow(quality)
    return (
        f"only {share:.1f}% of the trained pairs follow {follow} after {episodes:,} episodes; train with more --episodes "
        "(or leave it out to size the training from the layout)"
    )


def default_training_warning(quality: CheckReport, model: Model, arrow: str) -> str | None:
    """A warning when a training sized from the layout (no --episodes) ends with pairs off the
    check's yardstick: how many, which, how many never arrive, and what would help."""
    if quality.optimal >= quality.pairs:
        return None
    t = model.training
    ran = t.get("episodes") or 0
    share = floored_percent(quality.optimal_fraction)
    stop = "ran its whole budget of" if not t.get("converged") else "stopped after"
    polish = t.get("polish")
    spent = plural(ran, "episode")
    budget = t.get("budget")
    if isinstance(polish, dict) and polish.get("episodes") and isinstance(budget, int):
        spent = f"{plural(budget, 'episode')} and {polish['episodes']:,} more for the goals failing check"
    text = f"the training {stop} {spent} with only {share:.1f}% of the trained pairs following {_follow(quality)}"
    if quality.never_arrive:
        text += f"; {quality.never_arrive:,} pairs' greedy routes never arrive"
    if quality.worst_pairs:
        start, goal, gap = quality.worst_pairs[0]
        names = model.layout.names
        text += f" (e.g. {shown(names[start])}{arrow}{shown(names[goal])}: {'goes round in a loop' if gap is None else f'gap {gap:.4g}'})"
    more = f"train again with more episodes: {retrain_command(model, episodes=more_episodes(model))}"
    if quality.measure == "value" and quality.never_arrive == 0:
        more += " (or, if the gaps are near-ties that cannot matter, check with a larger --tolerance)"
    return f"{text}; {more}"


# ----------------------------------------------------------------------------------------------
# check


def check_record(report: CheckReport, names: Sequence[str], tolerance: float) -> dict[str, Any]:
    """``qroute check --format json``."""
    return {
        "optimal_fraction": report.optimal_fraction,
        "pairs": report.pairs,
        "optimal": report.optimal,
        "worst_gap": None if report.worst_gap is None else json_number(report.worst_gap),
        "worst_pairs": [
            {"start": names[s], "goal": names[g], "gap": None if gap is None else json_number(gap)} for s, g, gap in report.worst_pairs
        ],
        "measure": report.measure,
        "tolerance": json_number(tolerance),
        "yardstick": report.yardstick,
        "never_arrive": report.never_arrive,
    }


def check_lines(record: dict[str, Any], arrow: str) -> list[str]:
    """``qroute check`` as text, from its JSON record."""
    against = "the exact Bellman values under slip" if record["measure"] == "value" else f"shortest routes ({record['measure']})"
    gap = "never arrives" if record["worst_gap"] is None else f"{record['worst_gap']:.6g}"
    if record.get("yardstick") == "arrival":
        judged = (
            f"{record['optimal']:,} of {record['pairs']:,} pairs arrive: yardstick arrival, for SARSA's on-policy routes, "
            f"which may keep a safe distance; gaps against {against}"
        )
    else:
        judged = f"{record['optimal']:,} of {record['pairs']:,} pairs optimal against {against}, tolerance {record['tolerance']:g}"
    lines = [f"optimal_fraction {record['optimal_fraction']:.6g} ({judged})", f"worst_gap {gap}"]
    for pair in record["worst_pairs"]:
        lines.append(f"  {pair['start']}{arrow}{pair['goal']}: gap {'never arrives' if pair['gap'] is None else pair['gap']}")
    return lines


def scenario_lines(report: dict[str, Any], arrow: str) -> list[str]:
    """``qroute check --scenarios`` as text, from its JSON record (``checking.scenarios.scenario_report``)."""
    gap = "none routed" if report["worst_gap"] is None else f"{report['worst_gap']:.6g}"
    lines = [
        f"matched {report['matched']:,} of {report['lines']:,} scenario lines (optimal length within 1e-6 relative)",
        f"worst_gap {gap}",
    ]
    for line in report["worst_lines"]:
        lines.append(
            f"  line {line['line']}: {line['start']}{arrow}{line['goal']}: length {line['length']:.8g}, optimal {line['optimal']:.8g}"
        )
    if report["unroutable"]:
        first = report["unroutable"][0]
        lines.append(f"unroutable {len(report['unroutable']):,} lines (line {first['line']}: {first['error']})")
    return lines


# ----------------------------------------------------------------------------------------------
# simulate


def trips_record(stats: TripStats, hazards: bool) -> dict[str, Any]:
    """``qroute simulate --format json``; ``hazard_rate`` only where the layout has hazards."""
    return {
        "trips": stats.trips,
        "success_rate": stats.success_rate,
        **({"hazard_rate": stats.hazard_rate} if hazards else {}),
        "mean_steps": stats.mean_steps,
        "p95_steps": stats.p95_steps,
        "mean_return": json_number(stats.mean_return),
    }


def trips_text(stats: TripStats, hazards: bool) -> str:
    """``qroute simulate`` as text (no final newline)."""
    return (
        f"trips {stats.trips}\nsuccess_rate {stats.success_rate:.6g}\n"
        + (f"hazard_rate {stats.hazard_rate:.6g}\n" if hazards else "")
        + f"mean_steps {stats.mean_steps:.6g}\np95_steps {stats.p95_steps:.6g}\nmean_return {stats.mean_return:.6g}"
    )
