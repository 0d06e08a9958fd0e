"""Learning the Q-values: Q-learning (the default), SARSA and value iteration.

**All goals at once.** One training learns a Q-table for every trained goal (one column each), so
any start -> goal query is answered without retraining. Every sampled transition updates the
Q-value of its move for every goal, with that goal's reward.

**An episode.** In one episode the robot fleet explores every location at once: at each location,
for every goal, a robot chooses a move by the exploration rule. Each goal's robots therefore try
the location's current best move for that goal (exploitation) and each of its other moves with
probability epsilon (``--explore epsilon``) or with its Boltzmann weight exp((Q - V) / T) for that
goal (``--explore softmax``). With epsilon = 1 every allowed move is tried in every episode, which
is the seed's "random location, random move" iteration done for all of them.
SARSA always tries every move (exploring starts) and uses the rule for its next action a'.
Each tried move is one sampled transition (s, a, r, s'): under slip, s' is where the robot actually
ended up, and ``ROBOTS_PER_MOVE`` robots try each move, their targets averaged. An episode's
transitions are applied as numpy arrays, all at once in small trainings, band by band across the
floor in large ones or ones with long routes (see ``sweep_orders``), with the TD update

    Q(s,a) <- Q(s,a) + alpha * (r + gamma * max_a' Q(s',a') - Q(s,a))      (Q-learning)
    Q(s,a) <- Q(s,a) + alpha * (r + gamma * Q(s',a') - Q(s,a)),  a' ~ the exploration rule (SARSA)

All at once, values travel about one move per episode, so a layout whose longest route has D
moves needs a little more than D episodes; band by band, they travel many moves per episode and
long winding corridors need a handful. Without slip, Q-learning that tries every move under the
living penalty starts from "no route known" (the floor value) rather than from a guess, so that
no value first has to unlearn a wrong one (see ``_learn_from_floor``). When ``episodes`` is not
given, qroute sizes the budget from the layout and, for deterministic Q-learning, freezes each goal
once its TD errors are below a quarter of the gap between neighbouring route values (within a few
float32 steps where moves have different lengths), and SARSA freezes each goal once its greedy
routes keep their lengths and all arrive (``qroute.learning.stopping``); training stops when every
goal is frozen. Under slip such a Q-learning training runs its budget, and then the goals that
fail ``check`` learn on (``qroute.learning.polish``). SARSA, like training under slip, averages
``ROBOTS_PER_MOVE`` sampled targets per move and lowers its step size as episodes go by (``step_size``).

**The learning curve.** Every training records one (``qroute.learning.curve``): the largest TD
error of learned values at measured episodes and the share of pairs that check would pass at each
chunk's end, from draws of its own, so the Q-values do not depend on it.

**Shards.** A goal's Q-values depend only on the seed, the layout, the plan and that goal, not on
which other goals are trained with it (``train(plan, columns=...)``, used by ``qroute.learning.cluster``):
the draws all goals share (where slipping robots land) come from one generator seeded with the
seed and are drawn for every move whatever the goals; the per-goal draws (exploration, SARSA's
a') are counter-based (``qroute.learning.draws``), keyed by the goal; the sweep order and the floor value
come from the plan's goals; and each goal freezes on its own.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import cast

import numpy as np

from qroute.checking.optimality import CheckReport, check_model
from qroute.layouts.layout import Layout
from qroute.layouts.moves import MoveTable
from qroute.learning import draws, polish, stopping
from qroute.learning.curve import CurveRecorder
from qroute.learning.plan import SMALLEST_TEMPERATURE, Plan, TrainingOptions, full_step_episodes
from qroute.mdp.environment import Environment, floor_value, route_values
from qroute.mdp.exact import breadth_first_bands, value_iteration
from qroute.model.records import AskedOptions, ChunkRecord, CurveRecord, ModelOptions, TrainingRecord
from qroute.model.trained import Model
from qroute.progress import REPORT_SECONDS, Chunk, ProgressReport


def train(
    plan: Plan,
    progress: Callable[[ProgressReport], None] | None = None,
    columns: np.ndarray | None = None,
    judged: Callable[[CheckReport], None] | None = None,
) -> Model:
    """Run the planned training and return the model (nothing is written to disk here).

    ``columns``: train only these of the plan's goals (positions in ``plan.goals``), a shard; every
    goal learns the same Q-values whichever goals are trained with it (Q-learning and SARSA
    bit for bit; value iteration to within its tolerance). ``judged``: called with the model's
    check (``check_model`` with the plan's routes) when the training made one that still holds: a
    default Q-learning training under slip is judged at its budget's end, and its failing goals
    learn on (``qroute.learning.polish``); not called when some did, or when nothing was judged."""
    started = time.perf_counter()
    goals = plan.goals if columns is None else plan.goals[np.asarray(columns, dtype=np.int64)]
    env = goal_environment(plan, goals)
    rng = np.random.default_rng(plan.options.seed)
    if plan.options.method == "value-iteration":
        solved = value_iteration(env, progress=progress)
        result = _Result(solved.q.astype(env.dtype), solved.q_stay.astype(env.dtype), solved.sweeps, solved.settled, [])
    else:
        result = _temporal_difference(env, plan, rng, progress)
    options = model_options(plan)
    polished = None
    if plan.options.method != "value-iteration" and polish.applies(plan):
        hops = plan.hops if plan.hops is not None and plan.hops.shape == (plan.layout.size, len(goals)) else None
        budget_model = Model(plan.layout, goals, result.q, result.q_stay, plan.rewards, plan.slip, options, {}, environment=env)
        polished = polish.polish(
            plan,
            budget_model,
            rng,
            lambda some: goal_environment(plan, some, env.stuck_value),
            lambda e: step_size(plan, e),
            hops,
            progress,
        )
        if polished.q is not None and polished.q_stay is not None:
            result.q, result.q_stay = polished.q, polished.q_stay
            result.episodes += polished.episodes
            result.history.extend(polished.history)
    training: TrainingRecord = {
        "episodes": result.episodes,
        "budget": plan.budget if plan.options.method != "value-iteration" else None,
        "converged": result.converged,
        "seconds": round(time.perf_counter() - started, 4),
        "longest_route": plan.longest_route,
        "history": [cast(ChunkRecord, asdict(c)) for c in result.history],
    }
    if result.curve is not None:
        training["curve"] = result.curve
    if polished is not None:
        training["polish"] = polished.record()
    # the environment trained in: a shard's check uses the floor value of the whole training
    if judged is not None and polished is not None and polished.report is not None:
        judged(polished.report)
    return Model(plan.layout, goals, result.q, result.q_stay, plan.rewards, plan.slip, options, training, environment=env)


def train_and_check(
    plan: Plan,
    progress: Callable[[ProgressReport], None] | None = None,
    columns: np.ndarray | None = None,
    hops: np.ndarray | None = None,
) -> tuple[Model, CheckReport]:
    """``train``, then the trained model's check (``check_model`` with ``hops``, the routes of the
    trained goals); a training judged at its budget's end and left as it was (``polish``) is not
    checked twice. ``train`` is given ``judged`` only where a judgement can happen."""
    if not polish.applies(plan):
        model = train(plan, progress=progress) if columns is None else train(plan, progress=progress, columns=columns)
        return model, check_model(model, hops=hops, progress=progress)
    judged: list[CheckReport] = []
    model = train(plan, progress=progress, columns=columns, judged=judged.append)
    return model, judged[0] if judged else check_model(model, hops=hops, progress=progress)


def model_options(plan: Plan) -> ModelOptions:
    """The options a model records: what was asked, with the defaults the plan chose filled in."""
    asked = plan.options
    return ModelOptions(
        method=asked.method,
        alpha=plan.alpha,
        gamma=plan.rewards.gamma,
        episodes=asked.episodes,
        epsilon=plan.epsilon,
        explore=asked.explore,
        temperature=asked.temperature,
        decay=plan.decay,
        seed=asked.seed,
        rewards=plan.rewards.scheme,
        slip=plan.slip,
        alpha_decay=asked.alpha_decay,
        goals=[plan.layout.names[g] for g in plan.goals] if asked.goals else None,
        asked=asked_options(asked),
    )


_CHOSEN_BY_THE_PLAN = ("alpha", "gamma", "epsilon", "decay", "rewards", "slip")  # None: the plan chooses


def asked_options(asked: TrainingOptions) -> AskedOptions:
    """The options given (``ModelOptions.asked``): the plan's choices among them only where the
    user made them, and how the layout was read."""
    given = {name: getattr(asked, name) for name in _CHOSEN_BY_THE_PLAN if getattr(asked, name) is not None}
    if asked.precision != "auto":
        given["precision"] = asked.precision
    return cast(AskedOptions, given | dict(asked.read_with))


def goal_environment(plan: Plan, goals: np.ndarray, floor: float | np.floating | None = None) -> Environment:
    """The environment of some of the plan's goals, with the floor value of all of them (the
    floor depends on the goal rewards' sum), so that a shard learns what the whole training does."""
    env = Environment(plan.layout, goals, plan.rewards, plan.slip)
    if floor is None and len(goals) != len(plan.goals):
        bonus = np.array([plan.layout.goal_reward(g) for g in plan.goals], dtype=env.dtype).astype(np.float64)
        floor = floor_value(plan.rewards.terminal, float(np.abs(env.move_reward.astype(np.float64)).sum()), float(np.abs(bonus).sum()))
    if floor is not None:
        env.stuck_value = env.dtype(floor)
    return env


@dataclass
class _Result:
    q: np.ndarray
    q_stay: np.ndarray
    episodes: int
    converged: bool
    history: list[Chunk] = field(default_factory=list)
    curve: CurveRecord | None = None


@dataclass
class _Block:
    """Locations whose moves are updated together; None: all of them (the in-place fast path)."""

    locations: np.ndarray | None
    moves: np.ndarray | None
    table: MoveTable | None


# Under slip, this many robots try each move in an episode and their TD targets are averaged into
# one update (a mini-batch): the sampled slips' noise shrinks eightfold, so the greedy policy settles
# on the optimal one in the default budget instead of flickering between near-equal moves.
ROBOTS_PER_MOVE = 8
# The error a Q-value ends with is the sampling noise of roughly its last 1 / (alpha (1 - gamma))
# episodes, which under destination-bonus rewards is large next to check's tolerance: the spread of
# the slips' outcomes near a destination is most of its value (999 / (1 - 0.75) on small-warehouse),
# and an error of 10 there is 1.3 seven moves away, enough to flip a near-tie of 1.2. Under slip the
# last third of a Q-learning budget has four times the robots (half the noise).
LATE_ROBOTS = 4
LATE_SHARE = 3
# Band-by-band updates cost a fixed overhead per band (a few dozen small numpy calls) and save
# about one episode per move of the longest route: they pay when the Q-values times the longest
# route reach this many per band.
BAND_VALUES = 1 << 15


def sweep_orders(layout: Layout, goals: int, longest_route: int = 0) -> list[list[_Block]]:
    """The orders in which an episode's transitions are applied.

    Small trainings with short routes apply all of an episode's transitions at once, and values
    travel one move per episode. Otherwise (at least ``BAND_VALUES`` per band of Q-values times
    the longest route) they are applied band by band across the floor, each band seeing the values
    that the band before it just learned, so that values travel many moves in one episode
    (asynchronous, Gauss-Seidel style updates; the TD update itself is unchanged). The bands are
    the locations at equal breadth-first distance (moves taken both ways) from a far location of
    their island, farthest band first, then nearest first; episodes alternate between the two.
    Every move goes to the same, the next or the previous band, so values travel the whole of a
    route that first heads toward that location and then away from it (as every route of a
    tree-like maze does) in two episodes, and of a route whose bands turn back k times in at most
    k + 2.
    """
    values = layout.move_count * goals * (longest_route + 2)
    if values < BAND_VALUES * 2:  # too small for bands whatever their number
        return [[_Block(None, None, None)]]
    bands = breadth_first_bands(layout).astype(np.int64)
    count = len(np.unique(bands))
    if count < 2 or values < BAND_VALUES * count:
        return [[_Block(None, None, None)]]
    blocks = _blocks(layout, bands)
    return [blocks[::-1], blocks]


def _blocks(layout: Layout, key: np.ndarray) -> list[_Block]:
    """One block per value of ``key``, in increasing order: its locations and their moves."""
    order = np.argsort(key, kind="stable")
    bounds = np.flatnonzero(np.diff(key[order])) + 1
    degrees = np.diff(layout.indptr)
    blocks = []
    for locations in np.split(order, bounds):
        locations = np.sort(locations)
        counts = degrees[locations]
        total = int(counts.sum())
        offsets = np.repeat(layout.indptr[locations] - (np.cumsum(counts) - counts), counts)
        moves = offsets + np.arange(total)
        blocks.append(_Block(locations, moves.astype(np.int64), MoveTable(layout.indptr, locations, degrees)))
    return blocks


def _temporal_difference(env: Environment, plan: Plan, rng: np.random.Generator, progress) -> _Result:
    """Q-learning or SARSA for the environment's goals (all of the plan's, or a shard of them).

    Each goal's values depend only on the seed, the layout, the plan and that goal: the transitions
    all goals share (where a slipping robot lands) come from ``rng``, seeded alone and drawn for
    every move whatever the goals; per-goal draws come from ``qroute.learning.draws``, keyed by the goal;
    and a goal whose TD errors fall below the tolerance stops learning (it is frozen) on its own."""
    opts = plan.options
    layout = env.layout
    table = env.moves
    sarsa = opts.method == "sarsa"
    seed = opts.seed
    epsilon, temperature = plan.epsilon, opts.temperature
    # SARSA tries every move in every episode (exploring starts); its exploration rule is the policy
    # whose next action a' it learns from. Q-learning's rule decides which moves each goal's robots try.
    explore_all_moves = sarsa or (opts.explore == "epsilon" and epsilon >= 1.0 and plan.decay == 1.0)
    # When robots choose what to try, unknown moves must look promising or they are never tried:
    # start from the best value any route could have (optimism), and let experience lower it.
    # When every move is tried without slip under the living penalty, start instead from the floor
    # value, "no route known yet" (see _learn_from_floor): no value then has to unlearn a guess.
    unknown_start = env.rewards.terminal and plan.slip == 0 and explore_all_moves and not sarsa
    if unknown_start:
        q = np.full((layout.move_count, env.goal_count), env.stuck_value, dtype=env.dtype)
        q_stay = np.zeros(env.goal_count, env.dtype)
    else:
        q, q_stay = env.new_q(optimistic=not explore_all_moves)
    q_out, stay_out = q, q_stay  # frozen goals' values are kept here
    run_goals = env.goals
    active = np.arange(env.goal_count)  # the columns of q_out still learning, in q's order
    alpha = env.dtype(plan.alpha)
    tolerance = _tolerance(env, plan)
    # With every move tried and no slip, an episode's own TD errors are the full check.
    check_convergence = plan.auto_stop and plan.slip == 0 and not sarsa
    # SARSA's targets stay random: it stops where each goal's greedy policy is stable and arrives.
    check_stability = plan.auto_stop and plan.slip == 0 and sarsa
    interval = stopping.stable_interval(plan.longest_route)
    reachable = stopping.connected(layout, env.goals, plan.hops) if check_stability else None
    stable_lengths = None  # (N, G): every greedy route's length at the last stability check
    full_check_needed = not explore_all_moves
    chunk_size = max(1, plan.budget // 12)
    orders = sweep_orders(layout, len(plan.goals), plan.longest_route)  # the plan's goals, not the shard's
    measure_every = 2 if len(orders) > 1 else 4
    all_moves = np.arange(layout.move_count)
    history: list[Chunk] = []
    curve = CurveRecorder(
        plan,
        run_goals,
        measure_every,
        lambda goals: goal_environment(plan, goals),
        float(env.stuck_value) if unknown_start else None,
        chunk_size,
    )
    previous_best = table.best_moves(q)
    chunk_first, chunk_td, converged, episode = 1, 0.0, False, 0
    last_report = time.perf_counter()
    v: np.ndarray | None  # the episode's values; None once goals freeze, until the next episode
    for episode in range(1, plan.budget + 1):
        chunk_ends = episode % chunk_size == 0 or episode == plan.budget
        alpha = env.dtype(step_size(plan, episode))
        robots = robots_per_move(plan, episode)
        v = env.values(q, q_stay)
        tried = None  # (M, G): which moves each goal's robots try; None: every move
        if not explore_all_moves:
            tried = _tried(env, q, v, opts.explore, epsilon, temperature, draws.key(seed, draws.EXPLORE, episode))
        # TD errors cost two passes over Q: measure them every 4th episode (2nd when band by band,
        # which converges in fewer) and at a chunk's end.
        measure = chunk_ends or episode % measure_every == 0
        episode_td = np.zeros(env.goal_count)
        learned_td = episode_td if not unknown_start else np.zeros(env.goal_count)  # without the floor's jumps
        for block in orders[(episode - 1) % len(orders)]:
            whole = block.moves is None
            chosen = all_moves if block.moves is None else block.moves  # the test of whole, spelled out for mypy
            if len(chosen):
                delta = None
                informed = None
                for robot in range(robots):
                    made = env.executed(chosen, rng)
                    arrived = layout.targets[made]
                    if sarsa:
                        next_values = _next_action_values(
                            env, q, v, arrived, chosen, opts.explore, epsilon, temperature, draws.key(seed, episode, robot)
                        )
                    else:
                        next_values = v[arrived]
                    if unknown_start:
                        informed = next_values > env.stuck_value
                    target = env.td_targets(made, next_values)  # a fresh array, updated in place
                    delta = target if delta is None else np.add(delta, target, out=delta)
                assert delta is not None  # at least one robot ran
                if robots > 1:
                    delta /= robots
                current = q if whole else q[chosen]
                if unknown_start:
                    assert informed is not None  # set by every robot under unknown_start
                    np.maximum(
                        episode_td, _learn_from_floor(current, delta, informed, alpha, env.stuck_value, measure, learned_td), out=episode_td
                    )
                else:
                    delta -= current
                    if tried is not None:
                        np.copyto(delta, 0.0, where=~(tried if whole else tried[chosen]))
                    if measure and len(delta):
                        np.maximum(episode_td, np.maximum(delta.max(axis=0), -delta.min(axis=0)), out=episode_td)
                    if alpha != 1.0:
                        delta *= alpha
                    current += delta
                if not whole:
                    q[chosen] = current
            if block.locations is not None:  # later blocks see what this one learned
                assert block.table is not None  # _blocks gives a table with the locations
                v[block.locations] = block.table.reduce(q, np.maximum, env.stuck_value)
                env.settle_goals(v, q_stay)
        if not env.rewards.terminal:
            q_stay += alpha * (env.stay_targets(v) - q_stay)
        chunk_td = max(chunk_td, float(episode_td.max(initial=0.0)))
        if opts.explore == "epsilon":
            epsilon *= plan.decay
        else:
            temperature = max(temperature * plan.decay, SMALLEST_TEMPERATURE)
        point_due = measure and curve.measured(episode, float(learned_td.max(initial=0.0)))
        done = None  # which active goals converged this episode
        if check_convergence and not full_check_needed and measure:
            done = episode_td <= tolerance
        elif check_convergence and full_check_needed and chunk_ends:
            done = _full_td_errors(env, q, q_stay) <= tolerance
        elif check_stability and episode % interval == 0:
            assert reachable is not None  # computed whenever stability is checked
            lengths = stopping.route_lengths_now(Model(layout, env.goals, q, q_stay, plan.rewards, plan.slip, {}, {}))
            done = stopping.stable_and_arriving(lengths, stable_lengths, reachable)
            stable_lengths = lengths
        if (done is not None and done.any()) or (done is not None and not len(done)):
            q_out[:, active[done]] = q[:, done]
            stay_out[active[done]] = q_stay[done]
            converged = bool(done.all())
            if curve.floor is not None and not converged:  # the last goals are counted with the point below
                curve.frozen(q[:, done])
            if not converged:  # the others go on without the frozen goals
                keep = ~done
                active, q, q_stay, v = active[keep], q[:, keep], q_stay[keep], None
                previous_best = previous_best[:, keep]
                if check_stability:
                    assert reachable is not None  # computed whenever stability is checked
                    reachable = reachable[:, keep]
                    if stable_lengths is not None:
                        stable_lengths = stable_lengths[:, keep]
                env = goal_environment(plan, env.goals[keep], env.stuck_value)
        share = curve.share(q_out, stay_out, active, q, q_stay) if curve.wants_share(episode, point_due, chunk_ends or converged) else None
        if chunk_ends or converged or point_due:
            curve.count_unlearned(q)
            curve.point(episode, share)
        if chunk_ends or converged:
            best = table.best_moves(q)
            changed = float(np.mean(best != previous_best)) if best.size else 0.0
            previous_best = best
            chunk = Chunk(chunk_first, episode, chunk_td, changed, share if curve.every_pair else None)
            history.append(chunk)
            chunk_first, chunk_td = episode + 1, 0.0
            if progress:
                progress(ProgressReport(episode, plan.budget, chunk, phase="training"))
                last_report = time.perf_counter()
            if converged:
                break
        elif progress and time.perf_counter() - last_report >= REPORT_SECONDS:
            progress(ProgressReport(episode, plan.budget, None, phase="training"))
            last_report = time.perf_counter()
    if not converged and q is not q_out:
        q_out[:, active] = q
        stay_out[active] = q_stay
    return _Result(q_out, stay_out, episode, converged, history, curve.record())


def _learn_from_floor(
    current: np.ndarray, target: np.ndarray, informed: np.ndarray, alpha, floor, measure: bool, learned_td: np.ndarray | None = None
) -> np.ndarray:
    """The TD update, in place on ``current``, of Q-values that started at ``floor``: "no route known".

    A target is *informed* when the location it arrives at knows a route (its value is above the
    floor, or it is the destination); an uninformed target says nothing, and leaves its Q-value as
    it is. A Q-value's first informed target replaces it (step size 1: the floor it held was no
    estimate to average with, as a sample mean's first sample replaces its zero); after that, the
    TD update with step size alpha. The same fixed point, reached without first unlearning a guess.
    Returns each goal's largest |TD error| of the informed targets, (G,) (zeros unless ``measure``);
    ``learned_td``, if given, is raised to each goal's largest |TD error| of the values already
    learned (the floor's jumps left out: the learning curve's measure, ``qroute.learning.curve``).
    """
    first = informed & (current <= floor)
    learned = target[first]  # set as they are: current + (target - current) would round at the floor's scale
    delta = np.subtract(target, current, out=target)
    delta[~informed] = 0.0
    worst = np.zeros(delta.shape[1])
    if measure and len(delta):
        worst = np.maximum(delta.max(axis=0), -delta.min(axis=0)).astype(np.float64)
        if learned_td is not None:
            if first.any():
                delta[first] = 0.0  # harmless: the first ones are set to their targets below
                np.maximum(learned_td, np.maximum(delta.max(axis=0), -delta.min(axis=0)), out=learned_td)
            else:
                np.maximum(learned_td, worst, out=learned_td)
    if alpha != 1.0:
        delta *= alpha
    current += delta
    current[first] = learned
    return worst


def robots_per_move(plan: Plan, episode: int = 1) -> int:
    """How many robots try each move in an episode: one, or ``ROBOTS_PER_MOVE`` whose targets are
    averaged where targets are random (under slip, and SARSA's sampled next action); Q-learning
    under slip, in the last ``LATE_SHARE`` of the budget, ``LATE_ROBOTS`` times as many."""
    if plan.slip <= 0 and plan.options.method != "sarsa":
        return 1
    late = plan.slip > 0 and plan.options.method == "q-learning" and episode > plan.budget - plan.budget // LATE_SHARE
    return ROBOTS_PER_MOVE * LATE_ROBOTS if late else ROBOTS_PER_MOVE


def step_size(plan: Plan, episode: int) -> float:
    """The learning rate of an episode: alpha, or (under slip, and SARSA) alpha * tau / (tau + k)
    with tau four times the longest route and k the episodes since the values crossed the layout
    at the full rate (``full_step_episodes``: under slip, at most half the budget; none for SARSA
    without slip), so that the random slips are then averaged out (the sum of the rates diverges,
    the sum of squares does not)."""
    if (plan.slip <= 0 and plan.options.method != "sarsa") or not plan.options.alpha_decay:
        return plan.alpha
    tau = 4 * max(10, plan.longest_route)
    full = min(full_step_episodes(plan.longest_route, plan.alpha, plan.slip), plan.budget // 2)
    return plan.alpha * tau / (tau + max(0, episode - 1 - full))


def _tolerance(env: Environment, plan: Plan) -> float:
    """A TD error below which no greedy choice can still flip: a quarter of the smallest value gap."""
    if env.rewards.terminal and env.rewards.gamma == 1.0:
        if env.layout.weighted:
            # Routes of different lengths of moves can differ by far less than one move (8-connected:
            # 3 diagonals against 4 straight moves, 0.243): only values exact in the Q-values' precision are done.
            largest = abs(env.rewards.goal) + env.rewards.living_penalty * float(env.layout.distances.max(initial=1.0)) * (
                plan.longest_route + 1
            )
            return 4.0 * float(np.spacing(env.dtype(largest)))
        return 0.25 * env.rewards.living_penalty * float(env.layout.distances.min(initial=1.0))
    first = 1 if env.rewards.terminal else 0  # a terminal destination has no route value of its own
    values = route_values(env.rewards, np.arange(first, plan.longest_route + 2))
    gaps = -np.diff(values)
    return 0.25 * float(gaps.min(initial=1.0))


def _full_td_errors(env: Environment, q: np.ndarray, q_stay: np.ndarray) -> np.ndarray:
    """Each goal's largest |TD error| over every move (and its stay), (G,)."""
    v = env.values(q, q_stay)
    all_moves = np.arange(env.layout.move_count)
    delta = env.td_targets(all_moves, v[env.layout.targets])
    delta -= q
    worst = np.abs(delta).max(axis=0, initial=0.0).astype(np.float64)
    if not env.rewards.terminal:
        worst = np.maximum(worst, np.abs(env.stay_targets(v) - q_stay))
    return worst


def _tried(env: Environment, q, v, explore: str, epsilon: float, temperature: float, key: int) -> np.ndarray:
    """Which moves each goal's robots try this episode, (M, G) bool: the greedy ones, and the others
    with probability epsilon or (softmax) exp((Q - V) / T), drawn per goal from the key."""
    gap = q - v[env.sources]
    uniform = draws.uniforms(key, np.arange(env.layout.move_count), env.goals)
    if explore == "epsilon":
        explored = uniform < epsilon
    else:
        explored = uniform < np.exp(np.minimum(gap, 0.0) / temperature)
    return (gap >= 0) | explored


def _next_action_values(env: Environment, q, v, arrived, chosen, explore, epsilon, temperature, key: int) -> np.ndarray:
    """SARSA: Q(s', a') with a' drawn by the exploration rule, for every arrival and goal; the draws
    keyed by the chosen move and the goal."""
    layout = env.layout
    g = env.goal_count
    values = v[arrived]
    degree = env.moves.degrees[arrived]
    first = layout.indptr[arrived]
    columns = np.arange(g)
    if explore == "epsilon":
        explores = (draws.uniforms(draws.key(key, draws.NEXT_EXPLORES), chosen, env.goals) < epsilon) & (degree > 0)[:, None]
        pick = (draws.uniforms(draws.key(key, draws.NEXT_PICK), chosen, env.goals) * np.maximum(degree, 1)[:, None]).astype(np.int64)
        random_q = q[first[:, None] + pick, columns]
        values = np.where(explores, random_q, values)
    else:
        # Gumbel-max draws a' with probability proportional to exp(Q(s', a') / T).
        best_score = np.full((len(arrived), g), -np.inf)
        for j in range(int(degree.max(initial=0))):
            rows = np.flatnonzero(degree > j)
            candidate = q[first[rows] + j]
            uniform = draws.uniforms(draws.key(key, draws.NEXT_GUMBEL, j), chosen[rows], env.goals)
            score = candidate / temperature - np.log(-np.log(uniform))
            better = score > best_score[rows]
            best_score[rows] = np.where(better, score, best_score[rows])
            values[rows] = np.where(better, candidate, values[rows])
    # Arriving at the destination: its value is fixed (terminal 0, or the stay value).
    at_goal = arrived[:, None] == env.goals[None, :]
    return np.where(at_goal, v[arrived], values).astype(env.dtype)
