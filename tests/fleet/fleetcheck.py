"""An independent validator for fleet plans, written from the rules (networkx for the moves), and
helpers shared by the fleet tests. It shares no code with qroute.fleet."""

from __future__ import annotations

import json
import re
from pathlib import Path

import networkx as nx
import yaml


def guitar_graph(layout_file: Path) -> nx.DiGraph:
    spec = yaml.safe_load(layout_file.read_text())
    graph = nx.DiGraph()
    graph.add_nodes_from(spec["locations"])
    for a, targets in spec["adjacency"].items():
        for b in targets:
            graph.add_edge(a, b)
            graph.add_edge(b, a)
    return graph


def map_graph(rows: list[str]) -> nx.DiGraph:
    """4-connected floor cells r<row>c<col> of a MovingAI map's rows ('.' floor)."""
    graph = nx.DiGraph()
    for r, row in enumerate(rows):
        for c, ch in enumerate(row):
            if ch == ".":
                graph.add_node(f"r{r}c{c}")
    for r, row in enumerate(rows):
        for c, ch in enumerate(row):
            if ch != ".":
                continue
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < len(rows) and 0 <= cc < len(row) and rows[rr][cc] == ".":
                    graph.add_edge(f"r{r}c{c}", f"r{rr}c{cc}")
    return graph


def validate(graph: nx.DiGraph, robots: list[dict]) -> list[str]:
    """Every rule broken by robots [{"start", "goal", "path"}] (paths padded at their ends), as text;
    [] for a valid plan. Also checks each arrival: the first step after which it stays at its goal."""
    problems = []
    horizon = max(len(r["path"]) for r in robots)
    paths = [r["path"] + [r["path"][-1]] * (horizon - len(r["path"])) for r in robots]
    for i, r in enumerate(robots):
        if paths[i][0] != r["start"]:
            problems.append(f"{i} wrong start")
        if paths[i][-1] != r["goal"]:
            problems.append(f"{i} goal not reached")
        for t in range(1, horizon):
            a, b = paths[i][t - 1], paths[i][t]
            if a != b and not graph.has_edge(a, b):
                problems.append(f"{i} jump at {t}")
        if "arrival" in r:
            arrival = next(t for t in range(horizon) if all(v == r["goal"] for v in paths[i][t:]))
            if r["arrival"] != arrival:
                problems.append(f"{i} arrival {r['arrival']} != {arrival}")
    for t in range(horizon):
        at = [p[t] for p in paths]
        if len(set(at)) != len(at):
            problems.append(f"vertex conflict at {t}")
        if t:
            moves = {(p[t - 1], p[t]) for p in paths if p[t - 1] != p[t]}
            if any((b, a) in moves for a, b in moves):
                problems.append(f"edge conflict at {t}")
    return problems


def json_robots(text: str) -> list[dict]:
    return json.loads(text)["robots"]


def parse_result(text: str) -> tuple[dict, list[list[tuple[int, int]]]]:
    """A LaCAM/PIBT result file, parsed as mapf-visualizer reads it: key=value lines, then
    ``t:(x,y),...`` after ``solution=``."""
    header, steps = {}, []
    lines = text.splitlines()
    at = lines.index("solution=")
    for line in lines[:at]:
        key, value = line.split("=", 1)
        header[key] = value
    for t, line in enumerate(lines[at + 1 :]):
        m = re.fullmatch(r"(\d+):((?:\(\d+,\d+\),)*)", line)
        assert m and int(m.group(1)) == t, line
        steps.append([(int(x), int(y)) for x, y in re.findall(r"\((\d+),(\d+)\)", m.group(2))])
    return header, steps
