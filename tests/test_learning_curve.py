"""The learning curve `train --curve` draws (issue 18): the TD error of learned values relative to
the first real update (no jump from the floor value), the share of pairs good by check's yardstick
for every layout size (a seeded sample of goals above a size, said in the legend), every label
inside the picture, and a model that does not depend on whether a curve was drawn."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import GUITAR, LAYOUTS

pytest.importorskip("matplotlib")
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from qroute.checking.optimality import check_model  # noqa: E402
from qroute.layouts.layout import load_layout  # noqa: E402
from qroute.learning import curve as curves  # noqa: E402
from qroute.learning.plan import TrainingOptions, plan_training  # noqa: E402
from qroute.learning.training import train  # noqa: E402
from qroute.model.trained import Model, open_model  # noqa: E402
from qroute.output.pictures import draw as pictures  # noqa: E402
from qroute.output.pictures.data import curve_series  # noqa: E402

SMALL = LAYOUTS / "small-warehouse.yaml"


def trained(path, **options):
    layout = load_layout(path)
    return layout, train(plan_training(layout, TrainingOptions(**options)))


@pytest.fixture(scope="module")
def guitar():
    return trained(GUITAR)


def drawn(monkeypatch, model, path):
    """Draw the model's curve and return the figure, laid out as saved."""
    figures = []
    real_save = pictures.save
    monkeypatch.setattr(pictures, "save", lambda fig, p: (figures.append(fig), real_save(fig, p)))
    pictures.draw_curve(path, model)
    (fig,) = figures
    FigureCanvasAgg(fig).draw()
    return fig


def texts(fig) -> list[Text]:
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


def test_the_td_error_is_relative_to_the_first_real_update_and_the_share_ends_at_100(guitar):
    _, model = guitar
    curve = model.training["curve"]
    reference = curve["reference"]
    first = next(p for p in curve["points"] if p["td_error"] > 0)
    assert reference == {"episode": first["episode"], "td_error": first["td_error"]} and reference["episode"] == 4
    series = curve_series(model.training)
    assert series["reference"] == 4 and series["episodes"][0] == 4 and series["td"][0] == 1.0
    assert series["td"][-1] < 1e-3  # converged: the largest error a thousandth of the first
    assert curve["yardstick"] == "shortest" and curve["sample"] is None
    assert model.training["history"][-1]["optimal_share"] == 1.0
    assert series["shares"][-1] == 100.0 and len(series["shares"]) == len(model.training["history"])
    assert series["share_label"] == "pairs on a shortest route (every trained pair)"
    assert series["unlearned"] is None  # destination-bonus rewards: no floor start


def test_a_training_from_the_floor_leaves_the_floor_jumps_out():
    _, model = trained(SMALL, rewards="living-penalty")
    history, curve = model.training["history"], model.training["curve"]
    floor = float(model.environment.stuck_value)
    assert history[0]["td_error"] > -floor / 2  # the chunks' own TD error is the floor's jump
    # every value was exact at its first update: no learned value ever had a TD error
    assert curve["reference"] is None and all(p["td_error"] == 0.0 for p in curve["points"])
    unlearned = [p["unlearned"] for p in curve["points"]]
    assert unlearned[0] > 0.5 and unlearned[-1] == 0.0 and unlearned == sorted(unlearned, reverse=True)
    assert history[-1]["optimal_share"] == 1.0


def test_large_layouts_measure_a_seeded_sample_of_goals_without_changing_the_model(monkeypatch, tmp_path):
    layout, whole = trained(SMALL, seed=3)
    monkeypatch.setattr(curves, "SHARE_PAIRS", 200)  # 48 x 48 pairs: too many to measure them all
    monkeypatch.setattr(curves, "SAMPLE_PAIRS", 200)  # 4 goals fit, the sample
    _, sampled = trained(SMALL, seed=3)
    assert np.array_equal(whole.q, sampled.q) and np.array_equal(whole.q_stay, sampled.q_stay)
    assert whole.training["history"][-1]["optimal_share"] == 1.0
    assert all(c["optimal_share"] is None for c in sampled.training["history"])  # not every pair: not the chunk's
    curve = sampled.training["curve"]
    plan = plan_training(layout, TrainingOptions(seed=3))
    columns = curves.sample_columns(plan, plan.goals)
    assert len(columns) == 4 and np.array_equal(columns, curves.sample_columns(plan, plan.goals))
    again = trained(SMALL, seed=4)[1].training["curve"]
    # the sample's pairs: every start of those goals, as check counts them
    picked = Model(layout, plan.goals[columns], sampled.q[:, columns], sampled.q_stay[columns], sampled.rewards, 0.0, {}, {})
    pairs = check_model(picked, worst=0).pairs
    assert curve["sample"] == {"goals": 4, "pairs": pairs} and pairs == 4 * 47
    assert again["sample"]["goals"] == 4
    ends = {c["last"] for c in sampled.training["history"]}
    first_chunk = sampled.training["history"][0]["last"]
    for point in curve["points"]:  # measured at the chunks' ends, and at every point of the first chunk
        assert (point["optimal_share"] is not None) == (point["episode"] in ends or point["episode"] < first_chunk)
    shares = [p["optimal_share"] for p in curve["points"] if p["optimal_share"] is not None]
    assert len(shares) > len(sampled.training["history"]) and shares[-1] == 1.0
    series = curve_series(sampled.training)
    assert series["share_label"] == f"pairs on a shortest route (sampled {pairs:,} pairs: every start of 4 goals)"
    fig = drawn(monkeypatch, sampled, tmp_path / "curve.png")
    assert series["share_label"] in [t.get_text() for t in texts(fig)]


def test_the_sample_of_a_layout_over_2000_locations():
    layout = load_layout(LAYOUTS / "large-warehouse.yaml")
    assert layout.size > 2000
    options = TrainingOptions(seed=0)
    fake = type("P", (), {"layout": layout, "slip": 0.0, "options": options})()
    goals = np.arange(layout.size)
    columns = curves.sample_columns(fake, goals)
    assert len(columns) == curves.SAMPLE_PAIRS // layout.size == 14
    assert np.array_equal(columns, curves.sample_columns(fake, goals))  # the same seed, the same goals
    other = curves.sample_columns(type("P", (), {"layout": layout, "slip": 0.0, "options": TrainingOptions(seed=1)})(), goals)
    assert not np.array_equal(columns, other)
    slipping = curves.sample_columns(type("P", (), {"layout": layout, "slip": 0.1, "options": options})(), goals)
    assert len(slipping) == curves.SLIP_SHARE_GOALS
    assert curves.sample_columns(fake, goals[:73]) is None  # 3,410 x 73 fit in SHARE_PAIRS: every pair
    assert len(curves.sample_columns(fake, goals[:74])) == 14


def test_under_slip_and_for_sarsa_the_share_is_checks_yardstick():
    _, slipping = trained(SMALL, slip=0.1, episodes=120)
    curve = slipping.training["curve"]
    assert curve["yardstick"] == "optimal" and curve["sample"]["goals"] == curves.SLIP_SHARE_GOALS
    series = curve_series(slipping.training)
    assert series["share_label"].startswith("pairs on an optimal route under slip (sampled ")
    assert len(series["shares"]) == len(slipping.training["history"])
    _, sarsa = trained(GUITAR, method="sarsa")
    assert sarsa.training["curve"]["yardstick"] == "arrival"
    assert curve_series(sarsa.training)["share_label"] == "pairs whose greedy route arrives (every trained pair)"
    assert sarsa.training["history"][-1]["optimal_share"] == 1.0


def test_every_label_is_inside_the_picture_and_ticks_are_plain(monkeypatch, guitar, tmp_path):
    _, model = guitar
    fig = drawn(monkeypatch, model, tmp_path / "curve.png")
    width, height = fig.bbox.width, fig.bbox.height
    assert (width, height) == (800, 600)
    shown = texts(fig)
    words = [t.get_text() for t in shown]
    assert "TD error (relative to episode 4)" in words and "share (%)" in words and "episodes" in words
    assert "largest TD error of learned values" in words and "pairs on a shortest route (every trained pair)" in words
    assert "greedy moves that changed in the chunk" in words
    assert "guitar-factory: learning curve (q-learning, 36 episodes)" in words
    renderer = fig.canvas.get_renderer()
    drawn_box = fig.get_tightbbox(renderer)  # every artist drawn, tick labels included, in inches
    assert drawn_box.x0 >= 0 and drawn_box.y0 >= 0 and drawn_box.x1 * fig.dpi <= width and drawn_box.y1 * fig.dpi <= height
    labels = [fig._suptitle, *(a.yaxis.label for a in fig.axes), fig.axes[1].xaxis.label]
    labels += [t for a in fig.axes for t in a.get_legend().get_texts()]
    labels += [t for a in fig.axes for t in a.get_yticklabels() + a.get_xticklabels() if t.get_text()]
    low, high = fig.axes[1].get_xlim()
    for text in labels:
        if text in fig.axes[1].get_xticklabels() and not low <= text.get_position()[0] <= high:
            continue  # a tick beyond the axis's end is not drawn
        box = text.get_window_extent(renderer)
        assert box.x0 >= 0 and box.y0 >= 0 and box.x1 <= width and box.y1 <= height, text.get_text()
    top = fig.axes[0]
    assert top.yaxis.get_offset_text().get_text() == ""
    ticks = [t.get_text() for t in top.get_yticklabels() if t.get_text()]
    assert "1" in ticks and "0.001" in ticks and not any("times" in t or "×" in t or "^" in t for t in ticks)


def test_a_floor_start_curve_says_why_it_has_no_td_line(monkeypatch, tmp_path):
    _, model = trained(SMALL, rewards="living-penalty")
    fig = drawn(monkeypatch, model, tmp_path / "curve.svg")
    words = [t.get_text() for t in texts(fig)]
    assert any(w.startswith("no learned value had a TD error") for w in words)
    assert "values still at the floor value" in words


def test_the_model_does_not_depend_on_the_curve(run, tmp_path):
    with_curve, without = tmp_path / "with.qmodel", tmp_path / "without.qmodel"
    assert run(["train", SMALL, "-q", "--seed", "5", "--model", with_curve, "--curve", tmp_path / "c.png"]).exit_code == 0
    assert run(["train", SMALL, "-q", "--seed", "5", "--model", without]).exit_code == 0
    a, b = open_model(with_curve), open_model(without)
    assert np.array_equal(a.q, b.q) and a.q.tobytes() == b.q.tobytes() and a.q_stay.tobytes() == b.q_stay.tobytes()
    assert {k: v for k, v in a.training.items() if k != "seconds"} == {k: v for k, v in b.training.items() if k != "seconds"}
    assert a.options == b.options


@pytest.mark.parametrize(
    ("path", "options"),
    [
        (SMALL, {}),
        (SMALL, {"method": "sarsa"}),
        (GUITAR, {"rewards": "living-penalty"}),
        (GUITAR, {"slip": 0.2, "goals": ("L1", "L5", "L9")}),  # under slip, up to 4 goals: every pair
        (GUITAR, {"slip": 0.1, "rewards": "living-penalty", "goals": ("L1", "L3")}),
        (GUITAR, {"slip": 0.1, "method": "sarsa", "goals": ("L2", "L4", "L6", "L8")}),
    ],
)
def test_the_share_during_training_is_what_check_says_at_that_episode(path, options):
    layout = load_layout(path)
    for episodes in (3, 7):
        plan = plan_training(layout, TrainingOptions(episodes=episodes, **options))
        model = train(plan)
        last = model.training["history"][-1]
        assert last["last"] == episodes
        assert last["optimal_share"] == check_model(model, worst=0).optimal_fraction


def test_an_8_connected_map_is_measured_on_its_distances(tmp_path):
    (tmp_path / "open.map").write_text("type octile\nheight 4\nwidth 5\nmap\n.....\n.@...\n...@.\n.....\n")
    layout = load_layout(tmp_path / "open.map", moves=8)
    for episodes in (2, 4):
        model = train(plan_training(layout, TrainingOptions(episodes=episodes)))
        assert model.training["history"][-1]["optimal_share"] == check_model(model, worst=0).optimal_fraction
