"""``QrouteEnv``: a qroute layout and goal as a Gymnasium environment (``qroute/Route-v0``).

The transitions and rewards are qroute's own model, ``qroute.mdp.environment.Environment``: the one
``train`` learns in and ``check`` judges with, built from the same plan ``qroute train LAYOUT
--goal GOAL`` makes (reward scheme, discount, slip). Nothing here re-derives a rule: a step is
``Environment.executed`` (the sampled slip), its reward ``Environment.reward_table``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from qroute.errors import OptionError, shown
from qroute.layouts.layout import Layout, load_layout
from qroute.learning.plan import TrainingOptions, plan_training
from qroute.mdp.environment import Environment, Rewards

RENDER_MODES = ("ansi", "rgb_array")
ROBOT_RGB = (0, 229, 255)  # palette.START, cyan: the robot in rgb_array pictures


def default_max_steps(layout: Layout) -> int:
    """The episode length cap when none is given: ``qroute simulate``'s (20 x locations, at least 1,000)."""
    return max(1000, 20 * layout.size)


class QrouteEnv(gymnasium.Env):
    """A robot on a qroute layout heading for one goal.

    ``QrouteEnv(layout, goal, *, start=None, max_episode_steps=None, render_mode=None,
    rewards=None, gamma=None, slip=None, moves=None, slip_to=None)``; ``layout`` is a layout file
    (YAML or MovingAI ``.map``) or a ``Layout``; ``goal`` a location name (default: the layout's
    top-priority location). ``rewards``, ``gamma``, ``slip``, ``moves`` and ``slip_to`` are
    ``qroute train``'s ``--rewards``, ``--gamma``, ``--slip``, ``--moves`` and ``--slip-to``, and the
    model is the one ``qroute train LAYOUT --goal GOAL`` with those options trains in (the reward
    scheme is chosen for that one goal). ``QrouteEnv.for_model(model, goal)`` takes a trained
    model's layout, rewards and slip instead.

    **Observation**: ``Discrete(N)``, the location number, as qroute numbers locations (grids: floor
    cells row by row from the top left, blocked cells skipped); ``names[s]`` is its name.

    **Actions**: ``Discrete(k)``, ``k`` the largest number of moves out of a location. Action ``a``
    at location ``s`` is its ``a``-th move in the layout's order (``indptr[s] + a`` in qroute's CSR
    arrays). On compass grids every cell has every heading: ``N E S W`` (``N NE E SE S SW W NW``
    with 8 moves), a heading into a wall bumps (stays, costs a move). Under destination-bonus
    rewards the goal has one more action, *stay* (``stay_action``, numbered right after the goal's
    moves; ``k`` counts it), which pays the goal reward and keeps the robot there.
    ``info["action_mask"]`` (int8, ``k``) marks the actions allowed where the robot is (all zero in a
    terminal state).

    **A masked action** (one the mask does not allow) is refused by staying: the robot stays where it
    is (no slip), the episode goes on, and the step pays what standing still pays in qroute's model:
    under living-penalty rewards the cost of a bump, the living penalty for one unit of distance;
    under destination-bonus rewards nothing (only the goal's stay action pays). ``P`` lists it so.

    **Rewards and ends**: qroute's own (see ``qroute.mdp.environment``). Living-penalty rewards: a move
    costs ``living_penalty`` x its distance, the move arriving at the goal also pays the goal reward,
    and the goal is terminal; arriving at a hazard pays its reward plus the move's cost and is
    terminal. Destination-bonus rewards: every move pays ``rewards.move``, nothing is terminal (the
    robot at the goal may stay and collect the goal reward each step), and episodes end only by
    truncation. Values are discounted with ``gamma`` (the plan's). Rewards are the float32 numbers
    qroute's model holds (a living penalty of 0.04 costs 0.03999999910593033).

    **Slip**: the layout's (or ``slip``): ``slip_to: sides`` turns a slipping robot to each
    perpendicular heading with slip / 2, ``others`` to each of the location's other moves alike;
    drawn with the environment's generator (``reset(seed=...)``).

    **Episodes** start at ``start`` (a location name or number; ``reset(options={"start": NAME})``
    for one episode), or else at a location drawn uniformly from those that are not terminal (hazards, and
    the goal under living-penalty rewards) with the environment's generator. They are truncated
    after ``max_episode_steps`` steps (default: ``qroute simulate``'s cap, 20 x locations and at
    least 1,000). ``gymnasium.make(..., max_episode_steps=n)`` does not reach this cap: Gymnasium
    takes that keyword itself, wraps the environment in its ``TimeLimit`` and refuses n < 1 with its
    own ``ValueError``.

    **P**: ``P[s][a]`` is a list of ``(probability, next_state, reward, terminated)``, one entry per
    move the robot may actually make (the chosen one first, then where it may slip), as the toy-text
    environments give it; terminal states have ``[(1.0, s, 0.0, True)]`` for every action.

    **Rendering**: ``"ansi"`` the text map (``R`` the robot, ``G`` the goal, ``X`` hazards, ``#``
    blocked) and a line naming where the robot is and where each action leads; on a list of
    locations, that line. ``"rgb_array"``: the grid picture in qroute's colours, one block of pixels
    per cell, the robot a cyan disk; (H, W, 3) uint8, drawn in numpy (no matplotlib needed). A list
    of locations gets one block per location, placed by its ``positions:`` (or in reading order).

    Bad input is refused with qroute's own errors and the messages the CLI prints: a layout file
    that cannot be read (``LayoutError``), an unknown goal or start (``UnknownLocationError``), a
    hazard as the goal, ``max_episode_steps`` below 1, an option out of range (``OptionError``).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(
        self,
        layout: str | Path | Layout,
        goal: str | None = None,
        *,
        start: str | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        rewards: str | Rewards | None = None,
        gamma: float | None = None,
        slip: float | None = None,
        moves: int | None = None,
        slip_to: str | None = None,
    ):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise OptionError(f"render_mode must be one of {', '.join(RENDER_MODES)}, got {shown(render_mode)}")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer))):
            raise OptionError(f"max_episode_steps must be a whole number, got {shown(max_episode_steps)}")
        if max_episode_steps is not None and max_episode_steps < 1:
            raise OptionError(f"max_episode_steps must be at least 1, got {max_episode_steps}")
        if not isinstance(layout, Layout):
            layout = load_layout(layout, moves=moves, slip_to=slip_to)
        elif moves is not None or slip_to is not None:
            raise OptionError("moves and slip_to apply when the layout is read from a file; this Layout is built already")
        if goal is None:
            if layout.top_priority is None:
                raise OptionError(f"layout {shown(layout.name)} gives no priorities, so it has no default goal; give goal=NAME")
            goal = layout.names[layout.top_priority]
        if isinstance(rewards, Rewards):  # a trained model's (for_model): taken as it is
            goal_id = _goal_id(layout, str(goal))
            self.rewards, self.slip = rewards, float(layout.slip if slip is None else slip)
        else:
            plan = plan_training(layout, TrainingOptions(goals=(str(goal),), rewards=rewards, gamma=gamma, slip=slip))
            goal_id = int(plan.goals[0])
            self.rewards, self.slip = plan.rewards, float(plan.slip)
        self.layout = layout
        self.goal = goal_id
        self.names: Sequence[str] = layout.names
        self.goal_name = layout.names[goal_id]
        self.model = Environment(layout, np.array([goal_id]), self.rewards, self.slip)
        self.gamma = float(self.rewards.gamma)
        self.render_mode = render_mode
        self.max_episode_steps = int(max_episode_steps) if max_episode_steps is not None else default_max_steps(layout)

        n = layout.size
        degrees = layout.degrees.astype(np.int64)
        terminal = np.zeros(n, dtype=bool)
        terminal[list(layout.hazards)] = True
        if self.rewards.terminal:
            terminal[goal_id] = True
        self.terminal = terminal
        self.stay_action: int | None = None if self.rewards.terminal else int(degrees[goal_id])
        k = int(degrees.max(initial=1))
        if self.stay_action is not None:
            k = max(k, self.stay_action + 1)
        self.action_count = max(k, 1)
        mask = np.arange(self.action_count)[None, :] < degrees[:, None]
        if self.stay_action is not None:
            mask[goal_id, self.stay_action] = True
        mask[terminal] = False
        self.action_masks = mask.astype(np.int8)
        self.move_rewards, stay_reward = self.model.reward_table(goal_id)
        self.stay_reward = float(stay_reward) if stay_reward is not None else None
        # a masked action: stay; under the living penalty it costs a bump (one unit of distance)
        self.masked_reward = float(-np.float32(self.rewards.living_penalty)) if self.rewards.terminal else 0.0
        self.starts = np.flatnonzero(~terminal)
        self.start = None if start is None else self._location(start)

        self.observation_space = spaces.Discrete(n)
        self.action_space = spaces.Discrete(self.action_count)
        self.state = int(self.start) if self.start is not None else int(self.starts[0])
        self.steps = 0
        self.last_action: int | None = None
        self._P: dict | None = None
        self._graph_cells: np.ndarray | None = None

    @classmethod
    def for_model(cls, model, goal: str, **kwargs: Any) -> QrouteEnv:
        """The environment of a trained model (``qroute.model.trained.open_model``): its layout, its reward
        scheme and discount, its slip; ``goal`` must be one it was trained for."""
        column = model.column(model.layout.index(goal))  # RouteError, as `route` says, for an untrained goal
        del column
        return cls(model.layout, goal, rewards=model.rewards, slip=model.slip, **kwargs)

    # ------------------------------------------------------------------------------------------
    # Gymnasium's API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        start = (options or {}).get("start")
        if start is not None:
            self.state = self._location(start)
        elif self.start is not None:
            self.state = int(self.start)
        else:
            self.state = int(self.starts[int(self.np_random.integers(len(self.starts)))])
        self.steps = 0
        self.last_action = None
        return self.state, self._info(1.0)

    def step(self, action):
        s = self.state
        a = int(action)
        if not 0 <= a < self.action_count:
            raise OptionError(f"action must be in 0..{self.action_count - 1}, got {shown(action)}")
        self.steps += 1
        self.last_action = a
        probability = 1.0
        if self.terminal[s]:
            reward, s2, terminated = 0.0, s, True
        elif not self.action_masks[s, a]:
            reward, s2, terminated = self.masked_reward, s, False
        elif self.stay_reward is not None and a == self.stay_action and s == self.goal:
            reward, s2, terminated = self.stay_reward, s, False
        else:
            chosen = int(self.layout.indptr[s]) + a
            made = int(self.model.executed(np.array([chosen], dtype=np.int64), self.np_random)[0])
            s2 = int(self.layout.targets[made])
            reward = float(self.move_rewards[made])
            terminated = bool(self.terminal[s2])
            if self.slip > 0.0:
                probability = self._probability(s, a, s2)
        self.state = s2
        truncated = not terminated and self.steps >= self.max_episode_steps
        return s2, float(reward), bool(terminated), bool(truncated), self._info(probability)

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; give render_mode='ansi' or 'rgb_array'")
            return None
        if self.render_mode == "ansi":
            return self.text()
        return self.picture()

    # ------------------------------------------------------------------------------------------
    # The model, as toy-text environments give it

    @property
    def P(self) -> dict[int, dict[int, list[tuple[float, int, float, bool]]]]:
        """``{s: {a: [(probability, next_state, reward, terminated), ...]}}`` (see the class docstring)."""
        if self._P is None:
            self._P = {s: {a: self.outcomes(s, a) for a in range(self.action_count)} for s in range(self.layout.size)}
        return self._P

    def outcomes(self, s: int, a: int) -> list[tuple[float, int, float, bool]]:
        """``P[s][a]``: where action ``a`` at location ``s`` leads, with which probability and reward."""
        if self.terminal[s]:
            return [(1.0, s, 0.0, True)]
        if not self.action_masks[s, a]:
            return [(1.0, s, self.masked_reward, False)]
        if self.stay_reward is not None and a == self.stay_action and s == self.goal:
            return [(1.0, s, self.stay_reward, False)]
        chosen = int(self.layout.indptr[s]) + a
        out = []
        for p, made in self.executed_moves(chosen):
            s2 = int(self.layout.targets[made])
            out.append((p, s2, float(self.move_rewards[made]), bool(self.terminal[s2])))
        return out

    def executed_moves(self, chosen: int) -> list[tuple[float, int]]:
        """The moves a robot choosing move ``chosen`` makes, with their probabilities: the slip model
        of ``Environment.executed`` and ``qroute.mdp.exact.expected_move_values``, in the environment's
        own terms (its ``side_moves``, its layout's degrees)."""
        slip = self.slip
        if slip <= 0.0:
            return [(1.0, chosen)]
        src = int(self.layout.sources[chosen])
        if self.layout.slip_to == "sides":
            ids = np.array([chosen])
            left = int(self.model.side_moves(ids, np.array([src]), True)[0])
            right = int(self.model.side_moves(ids, np.array([src]), False)[0])
            return [(1.0 - slip, chosen), (slip / 2, left), (slip / 2, right)]
        first, degree = int(self.layout.indptr[src]), int(self.layout.degrees[src])
        if degree <= 1:
            return [(1.0, chosen)]
        return [(1.0 - slip, chosen)] + [(slip / (degree - 1), m) for m in range(first, first + degree) if m != chosen]

    def _probability(self, s: int, a: int, s2: int) -> float:
        return float(sum(p for p, target, _, _ in self.outcomes(s, a) if target == s2))

    # ------------------------------------------------------------------------------------------
    # Pictures

    def text(self) -> str:
        """The ansi picture: the map with the robot (grids), and where the robot is and each action leads."""
        s = self.state
        lines = []
        grid = self.layout.grid
        if grid is not None:
            for r, row in enumerate(grid.rows):
                chars = []
                for c, char in enumerate(row):
                    loc = int(grid.cell_location[r, c])
                    if loc < 0:
                        chars.append("#")
                    elif loc == s:
                        chars.append("R")
                    elif loc == self.goal:
                        chars.append("G")
                    elif loc in self.layout.hazards:
                        chars.append("X")
                    else:
                        chars.append(char if char in "<>^v" else ".")
                lines.append("".join(chars))
        where = f"robot at {self.names[s]}, goal {self.goal_name}"
        if self.last_action is not None:
            where += f", after action {self.last_action}"
        lines.append(where)
        if not self.terminal[s]:
            from qroute.output.render import heading_names

            headings = heading_names(self.layout)
            moves = []
            for a in np.flatnonzero(self.action_masks[s]).tolist():
                if a == self.stay_action and s == self.goal:
                    moves.append(f"{a} stay")
                else:
                    label = f" {headings[a]}" if headings else ""
                    moves.append(f"{a}{label} {self.names[int(self.layout.targets[self.layout.indptr[s] + a])]}")
            lines.append("actions: " + ", ".join(moves))
        else:
            lines.append("the trip has ended")
        return "\n".join(lines) + "\n"

    def picture(self, block: int | None = None) -> np.ndarray:
        """The rgb_array picture, (H, W, 3) uint8: a block of pixels per cell, walls dark, hazards
        brown, the goal red, the robot a cyan disk (``qroute.output.palette``'s colours). A list of
        locations is drawn as one block per location (no moves drawn), placed by the layout's
        ``positions:`` where it gives them all, else in reading order on a square."""
        from qroute.output import palette

        cells = self._cells()
        height, width = cells.shape
        block = block or max(2, min(32, 512 // max(height, width, 1)))
        colours = np.tile(np.array(palette.rgb(palette.FLOOR), dtype=np.uint8), (self.layout.size, 1))
        if self.layout.hazards:
            colours[list(self.layout.hazards)] = palette.rgb(palette.HAZARD)
        colours[self.goal] = palette.rgb(palette.GOAL)
        picture = np.where((cells >= 0)[:, :, None], colours[np.maximum(cells, 0)], np.array(palette.rgb(palette.WALL), dtype=np.uint8))
        raster = np.repeat(np.repeat(picture, block, axis=0), block, axis=1)
        if block >= 6:  # a thin line between cells, so that floor cells can be counted
            lines = np.zeros((height * block, width * block), dtype=bool)
            lines[block - 1 :: block, :] = True
            lines[:, block - 1 :: block] = True
            lines &= np.repeat(np.repeat(cells >= 0, block, axis=0), block, axis=1)
            raster[lines] = (raster[lines] * 0.8).astype(np.uint8)
        r, c = (int(x[0]) for x in np.nonzero(cells == self.state))
        yy, xx = np.mgrid[0:block, 0:block]
        centre = (block - 1) / 2
        disk = (yy - centre) ** 2 + (xx - centre) ** 2 <= (0.36 * block) ** 2 + 0.25
        cell = raster[r * block : (r + 1) * block, c * block : (c + 1) * block]
        cell[disk] = ROBOT_RGB
        return np.ascontiguousarray(raster, dtype=np.uint8)

    def _cells(self) -> np.ndarray:
        """(rows, columns) int: the location drawn in each cell of the picture, -1 for none."""
        if self.layout.grid is not None:
            return self.layout.grid.cell_location
        if self._graph_cells is None:
            n = self.layout.size
            positions = self.layout.spec.get("positions") or {}
            placed = None
            if len(positions) == n:
                xy = np.array([positions[self.layout.names[i]] for i in range(n)], dtype=np.float64)
                xs, ys = np.unique(xy[:, 0], return_inverse=True), np.unique(xy[:, 1], return_inverse=True)
                col, row = xs[1], len(ys[0]) - 1 - ys[1]  # y upward
                if len(set(zip(row.tolist(), col.tolist()))) == n and len(xs[0]) * len(ys[0]) <= 16 * n:
                    placed = np.full((len(ys[0]), len(xs[0])), -1, dtype=np.int64)
                    placed[row, col] = np.arange(n)
            if placed is None:
                side = int(np.ceil(np.sqrt(n)))
                flat = np.full(side * side, -1, dtype=np.int64)
                flat[:n] = np.arange(n)
                placed = flat.reshape(side, side)
                placed = placed[(placed >= 0).any(axis=1)]
            self._graph_cells = placed
        return self._graph_cells

    # ------------------------------------------------------------------------------------------

    def _info(self, probability: float) -> dict[str, Any]:
        return {"action_mask": self.action_masks[self.state].copy(), "prob": probability, "location": self.names[self.state]}

    def _location(self, name: Any) -> int:
        """A start: a location name, or a location number (an observation)."""
        if isinstance(name, (int, np.integer)) and not isinstance(name, (bool, np.bool_)):
            if not 0 <= int(name) < self.layout.size:
                raise OptionError(f"start {int(name)} is not a location number 0..{self.layout.size - 1}")
            location = int(name)
        else:
            location = self.layout.index(str(name))
        if location in self.layout.hazards:
            raise OptionError(f"start {shown(self.names[location])} is a hazard: a trip that arrives there ends, so it never starts there")
        if self.terminal[location]:
            raise OptionError(f"start {shown(self.names[location])} is the goal, where a trip ends under {self.rewards.scheme} rewards")
        return location


def _goal_id(layout: Layout, name: str) -> int:
    from qroute.learning.plan import goal_ids

    return int(goal_ids(layout, (name,))[0])
