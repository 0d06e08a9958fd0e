"""What a model is, for ``qroute info``: its file, layout, goals, options and training result.

``describe`` gathers the facts as a JSON-ready dict (the ``--format json`` output); ``info_lines``
words them for people, one ``key value`` line each. Nothing here reads Q-values.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, TypeGuard

from qroute.model.store import FORMAT_VERSION
from qroute.model.trained import Model
from qroute.output.reports import polish_text

_LISTED_GOALS = 12  # goals named in the text form; JSON lists them all


def describe(model: Model, path: Path) -> dict[str, Any]:
    layout = model.layout
    names = layout.names
    stations = set(layout.stations)
    goal_names = [names[g] for g in model.goals.tolist()]
    goal_names.sort(key=lambda n: n not in stations)  # stations first, each group in trained order
    training = model.training
    check = training.get("check")
    options = {k: v for k, v in model.options.items() if k != "goals"}
    meta = model.source.meta if model.source is not None else {}
    return {
        "path": str(path),
        "file_bytes": os.stat(path).st_size,
        "format_version": meta.get("format_version", FORMAT_VERSION),
        "qroute_version": model.version,
        "written_at": meta.get("written_at"),
        "layout": layout.name,
        "layout_source": layout.source,
        "layout_hash": layout.content_hash,
        "locations": layout.size,
        "moves": layout.move_count,
        "stations": sorted(stations),
        "goal_count": len(goal_names),
        "goals": goal_names,
        "all_locations_are_goals": len(goal_names) == layout.size,
        "rewards": model.rewards.as_dict(),
        "precision": model.rewards.precision,
        "slip": model.slip,
        "options": options,
        "episodes": training.get("episodes"),
        "converged": training.get("converged"),
        "training_seconds": training.get("seconds"),
        "polish": training.get("polish"),
        "check": check,
    }


def info_lines(d: dict[str, Any]) -> list[str]:
    size = d["file_bytes"]
    shown_size = f"{size / 1e6:.1f} MB" if size >= 1e6 else f"{size / 1e3:.1f} kB"
    goals = d["goals"]
    listed = ", ".join(goals[:_LISTED_GOALS]) + (f" and {len(goals) - _LISTED_GOALS:,} more" if len(goals) > _LISTED_GOALS else "")
    what = "every location" if d["all_locations_are_goals"] else listed
    r = d["rewards"]
    o = d["options"]
    method = o.get("method", "?")
    # The metadata validator allows training: {} and episodes: null (older or hand-made models):
    # every field the text form words is shown as '?' when it is missing.
    ran_count = _count_text(d["episodes"])
    if method == "value-iteration":
        ran = f"value iteration, {ran_count} sweeps"
    else:
        stop = "converged" if d["converged"] is True else "budget used" if d["converged"] is False else "?"
        ran = f"{method}, {ran_count} episodes ({stop}{polish_text(d.get('polish'))})"
    lines = [
        f"model      {d['path']} ({shown_size}, format {d['format_version']}, written by qroute {d['qroute_version']})",
        f"layout     {d['layout']} from {d['layout_source']}, sha256 {d['layout_hash'][:16]}",
        f"locations  {d['locations']:,} ({d['moves']:,} moves" + (f", stations {', '.join(d['stations'])})" if d["stations"] else ")"),
        f"goals      {d['goal_count']:,}: {what}",
        f"trained    {d['written_at'] or '?'}: {ran} in {d['training_seconds'] or 0:.2f} s",
        f"rewards    {r['scheme']}, gamma {r['gamma']:.10g}"
        + (
            f", goal {r['goal']:g}, move {r['move']:g}"
            if r["scheme"] == "destination-bonus"
            else f", goal {r['goal']:g}, living penalty {r['living_penalty']:g}"
        )
        + _precision_text(d.get("precision")),
        f"slip       {d['slip']:g}",
        "options    "
        + ", ".join(f"{k} {_value(v)}" for k, v in o.items() if k not in ("method", "rewards", "slip", "gamma", "asked"))
        + _given(o.get("asked")),
    ]
    check = _usable_check(d.get("check"))
    if check:
        share = math.floor(1000 * check["optimal"] / check["pairs"]) / 10 if check["pairs"] else 100.0
        kind = "optimal (exact Bellman values under slip)" if check["measure"] == "value" else f"shortest ({check['measure']})"
        if check.get("yardstick") == "arrival":
            kind = "arriving (SARSA's yardstick)"
        lines.append(f"routes     {share:.1f}% {kind}: {check['optimal']:,} of {check['pairs']:,} trained pairs, when trained")
    return lines


def _precision_text(precision: Any) -> str:
    if precision == "float64":
        return "; Q-values float64 (8 bytes each: float32 could not tell the routes apart)"
    return "; Q-values float32"


def _count_text(v: Any) -> str:
    return f"{v:,}" if isinstance(v, int) and not isinstance(v, bool) else "?"


def _usable_check(check: Any) -> dict | None:
    """training.check as ``train`` writes it, or None: the validator does not look inside it, so a
    model may hold anything there (JSON shows it as it is; the text form leaves it out)."""
    if not isinstance(check, dict):
        return None
    pairs, optimal = check.get("pairs"), check.get("optimal")
    if not (_count(pairs) and _count(optimal)) or optimal > pairs:
        return None
    if not isinstance(check.get("measure"), str):
        return None
    return check


def _given(asked: Any) -> str:
    """The options as given on the command line (``ModelOptions.asked``), for the options line."""
    if not isinstance(asked, dict) or not asked:
        return ""
    shown = (f"{k} {' '.join(map(_value, v)) if isinstance(v, list) else _value(v)}" for k, v in asked.items())
    return "; given: " + ", ".join(shown)


def _value(v: Any) -> str:
    if v is None:
        return "default"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.10g}"
    return str(v)


def _count(value: object) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0
