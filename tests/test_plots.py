"""Figures F1-F10 and tables T1-T5 on small synthetic tables (schemas of docs/architecture.md)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from aamrepro.analysis import metrics as analysis
from aamrepro.config import Config
from aamrepro.files import write_json
from aamrepro.presentation import plots
from aamrepro.sim.corridor import Corridor

DENSITIES = (4, 8, 12)
SEPS = (150.0, 250.0, 350.0)


# --------------------------------------------------------------------------------------------
# synthetic tables
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scenarios() -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows = []
    for n in DENSITIES:
        for s in SEPS:
            for t in ("uav", "evtol", "all"):
                rows.append({"policy": "dqn", "surveillance": "paper", "n_agents": n,
                             "separation_m": s, "type": t, "episodes": 5,
                             "los_events": int(n * s / 100 + rng.integers(0, 3)),
                             "collisions": int(n == 12 and s == 350.0)})
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def episodes() -> pd.DataFrame:
    rng = np.random.default_rng(1)
    rows = []
    for n, s in [(4, 150.0), (8, 250.0), (12, 150.0), (12, 350.0)]:
        for e in range(12):
            rows.append({"policy": "dqn", "surveillance": "paper", "n_agents": n,
                         "separation_m": s, "episode": e,
                         "reward": 100.0 * n + rng.normal(0, 20), "los_events": 1})
    return pd.DataFrame(rows)


def _encounter_steps() -> pd.DataFrame:
    rows = []
    classes = ["maintain", "speed", "turn", "maintain", "speed", "turn", "maintain", "maintain"]
    for k, agent in enumerate((3, 7)):
        for t in range(8):
            rows.append({"episode": 2, "t": t, "agent": agent, "type": "evtol",
                         "x": (-1) ** k * (60.0 - 5 * t), "y": 100.0 + 26.0 * t + 5 * k,
                         "z": 450.0, "vx": 0.5, "vy": 26.0 - k * 0.3 * t, "vz": 0.0,
                         "action_class": classes[(t + k) % len(classes)]})
    return pd.DataFrame(rows)


def _ylabels(fig: Figure) -> list[str]:
    return [ax.get_ylabel() for ax in fig.axes]


def _xlabels(fig: Figure) -> list[str]:
    return [ax.get_xlabel() for ax in fig.axes]


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------
def test_f1_corridor_from_corridor_object() -> None:
    corr = Corridor.from_local()
    fig = plots.plot_corridor(corr)
    ax = fig.axes[0]
    assert ax.name == "3d"
    assert "(m)" in ax.get_xlabel() and "(m)" in ax.get_ylabel() and "(m)" in ax.get_zlabel()
    # 8 lane prisms (one Poly3DCollection each) + 8 direction arrows
    polys = [c for c in ax.collections if type(c).__name__ == "Poly3DCollection"]
    assert len(polys) == 8
    lanes = plots.corridor_lanes(corr)
    assert len(lanes) == 8 and {ln["layer"] for ln in lanes} == {"uav", "evtol"}


def test_f1_corridor_from_endpoints() -> None:
    lanes = [{"name": "cruise_A", "layer": "uav", "entry": [0, 0, 150], "exit": [0, 2000, 150],
              "width": 50, "height": 50},
             {"name": "cruise_B", "layer": "evtol", "entry": [75, 2000, 450],
              "exit": [75, 0, 450], "width": 50, "height": 50}]
    fig = plots.plot_corridor(lanes)
    polys = [c for c in fig.axes[0].collections if type(c).__name__ == "Poly3DCollection"]
    assert len(polys) == 2
    # corners built from end points agree with the Corridor's own corners
    corr = Corridor.from_local()
    p1, p2 = corr.p1[0, 0], corr.p2[0, 0]
    np.testing.assert_allclose(plots._box_corners(p1, p2, 50.0, 50.0), corr.corners(0, 0),
                               atol=1e-9)


def test_f2_heatmap(scenarios: pd.DataFrame) -> None:
    fig = plots.plot_los_heatmap(scenarios)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "Minimum-separation threshold s (m)"
    assert ax.get_ylabel() == "Number of agents N"
    assert len(ax.texts) == len(DENSITIES) * len(SEPS)  # one annotation per scenario
    assert [t.get_text() for t in ax.get_xticklabels()] == ["150", "250", "350"]
    cbar = fig.axes[1]
    assert "LOS events" in cbar.get_ylabel()
    fig2 = plots.plot_los_heatmap(scenarios, per_episode=False)
    assert "total over 5 episodes" in fig2.axes[1].get_ylabel()


def test_f3_pareto(scenarios: pd.DataFrame) -> None:
    scores = analysis.pareto_scores(scenarios)
    fig = plots.plot_pareto(scores)
    ax = fig.axes[0]
    assert ax.get_xlabel().startswith("Safety score")
    assert ax.get_ylabel().startswith("Capacity score")
    n_front = int(scores["pareto"].sum())
    assert len(ax.lines) == 1 and len(ax.lines[0].get_xdata()) == n_front
    assert ax.lines[0].get_color() == plots.PARETO_COLORS["front"]
    offsets = sum(len(c.get_offsets()) for c in ax.collections)
    assert offsets == len(scores)
    colors = {tuple(np.round(c.get_facecolor()[0][:3], 3)) for c in ax.collections}
    assert (0.62, 0.62, 0.62) in {tuple(np.round(np.array(c), 2)) for c in colors}
    assert len(ax.texts) == n_front  # each front point annotated "(N, s)"
    # without a label column the categories are derived
    fig2 = plots.plot_pareto(scores.drop(columns="label"))
    assert sum(len(c.get_offsets()) for c in fig2.axes[0].collections) == len(scores)


def test_f4_action_shares() -> None:
    steps = pd.DataFrame({"action_class": ["maintain"] * 8 + ["turn", "speed"] * 3 +
                          ["vertical"] * 2, "los": [False] * 8 + [True] * 6 + [False, True]})
    shares = analysis.action_shares(steps)
    fig = plots.plot_action_shares(shares)
    ax = fig.axes[0]
    assert ax.get_ylabel() == "Share of agent-steps (%)"
    assert ax.get_xlabel() == "Action class"
    assert len(ax.patches) >= 2 * 5  # 5 classes x 2 states (legend patches may add more)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["SAFE", "LOS"]


def test_f5_f6_f7_encounter() -> None:
    steps = _encounter_steps()
    f5 = plots.plot_encounter_trajectories(steps)
    ax = f5.axes[0]
    assert ax.get_xlabel() == "East x (m)" and ax.get_ylabel() == "North y (m)"
    assert len(ax.lines) == 2
    markers = {c.get_paths()[0].vertices.shape[0] for c in ax.collections}
    assert len(ax.collections) == 2 * 3 and len(markers) == 3  # 3 classes x 2 agents
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"maintain", "speed", "turn"} <= set(legend)
    with pytest.raises(ValueError, match="exactly two agents"):
        plots.plot_encounter_trajectories(steps[steps["agent"] == 3])

    f6 = plots.plot_encounter_speeds(steps)
    assert f6.axes[0].get_ylabel() == "Speed |v| (m/s)"
    assert f6.axes[0].get_xlabel() == "Time step t (s)"
    assert len(f6.axes[0].lines) == 2

    ev = {"episode": 2, "i": 3, "j": 7}
    enc = analysis.encounter_steps(steps, ev)
    f7 = plots.plot_encounter_distance(enc, threshold_m=300.0)
    ax7 = f7.axes[0]
    assert ax7.get_ylabel() == "Pairwise distance (m)"
    assert len(ax7.lines) == 3  # distance, D_min, D_col
    assert len(ax7.lines[0].get_xdata()) == 8
    labels = [t.get_text() for t in ax7.get_legend().get_texts()]
    assert any("300 m" in t for t in labels) and any("10 m" in t for t in labels)


def test_f8_duration_bars() -> None:
    events = pd.DataFrame({"n_agents": [4, 4, 4, 8, 8, 8, 8], "separation_m": [150.0] * 7,
                           "duration_s": [1, 1, 3, 1, 5, 9, 2], "kind": "los"})
    hist = analysis.duration_histogram(events)
    fig = plots.plot_los_duration(hist)
    ax = fig.axes[0]
    assert ax.get_ylabel() == "LOS events (count)"
    assert len(ax.patches) == 2 * 4  # 2 configurations x 4 bins
    assert [t.get_text() for t in ax.texts] == ["3", "4"]  # bar totals
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["1 s", "2-3 s", "4-5 s",
                                                                   ">5 s"]


def test_f9_training_reward() -> None:
    log = pd.DataFrame({"episode": np.arange(1, 301),
                        "reward": np.linspace(-2000, 300, 300)})
    fig = plots.plot_training_reward(log, window=100)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "Training episode"
    assert "reward" in ax.get_ylabel().lower()
    assert len(ax.lines) == 3  # raw, moving average, zero line
    ma = ax.lines[1].get_ydata()
    np.testing.assert_allclose(ma[-1], log["reward"].iloc[-100:].mean())


def test_f10_test_rewards(episodes: pd.DataFrame) -> None:
    configs = [(4, 150.0), (12, 150.0), (12, 350.0)]
    fig = plots.plot_test_rewards(episodes, configs=configs, window=5)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 3
    assert [ax.get_title() for ax in visible] == [plots.scenario_label(*c) for c in configs]
    assert all(len(ax.lines) == 2 for ax in visible)
    assert visible[0].get_ylabel() == "Episode reward"
    fig_all = plots.plot_test_rewards(episodes)
    assert len([ax for ax in fig_all.axes if ax.get_visible()]) == 4


def test_save_figure_writes_png_and_pdf(tmp_path: Path) -> None:
    import matplotlib.image as mpimg

    fig = plots.plot_training_reward(pd.DataFrame({"episode": [1, 2, 3],
                                                   "reward": [1.0, 2.0, 3.0]}))
    paths = plots.save_figure(fig, tmp_path / "sub" / "F9_training_reward")
    assert [p.name for p in paths] == ["F9_training_reward.png", "F9_training_reward.pdf"]
    img = mpimg.imread(paths[0])
    assert min(img.shape[:2]) >= 300
    assert paths[1].read_bytes().startswith(b"%PDF")
    assert not [p for p in (tmp_path / "sub").iterdir() if p.name.startswith(".")]
    # deterministic bytes (no timestamps)
    again = plots.save_figure(fig, tmp_path / "again")
    assert again[0].read_bytes() == paths[0].read_bytes()
    assert again[1].read_bytes() == paths[1].read_bytes()


# --------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------
def test_t1_action_space() -> None:
    t1 = plots.table_action_space()
    assert len(t1) == 14
    assert list(t1["code"]) == list(range(14))
    assert list(t1["paper_number"]) == list(range(1, 15))
    assert t1.loc[0, "class"] == "maintain" and t1.loc[13, "class"] == "speed"
    assert t1.loc[9, "description (paper)"] == "Decrease current speed by 20%"


def test_t2_t3_t4_from_config() -> None:
    cfg = Config()
    t2 = plots.table_dqn_architecture(cfg)
    assert list(t2["neurons"]) == [28, 128, 128, 14]
    assert list(t2["neurons (paper)"]) == [28, 128, 128, 6]
    t3 = plots.table_hyperparameters(cfg)
    vals = dict(zip(t3["parameter"], t3["value"]))
    assert vals["Training episodes"] == "20,000" and vals["Batch size"] == "64"
    small = cfg.replace(train=cfg.train.replace(episodes=7))
    assert dict(zip(plots.table_hyperparameters(small)["parameter"],
                    plots.table_hyperparameters(small)["value"]))["Training episodes"] == "7"
    t4 = plots.table_scenario_grid(cfg)
    assert t4.shape == (10, 10)
    assert t4.iloc[0, 1] == "(4,150)" and t4.iloc[-1, -1] == "(24,350)"


def test_t5_stability(episodes: pd.DataFrame) -> None:
    st = analysis.stability_table(episodes, by=("n_agents", "separation_m"))
    t5 = plots.table_stability(st)
    assert list(t5.columns[:7]) == ["scenario", "n_agents", "separation_m", "mean reward",
                                    "std. dev.", "CV (%)", "stable?"]
    g = episodes.groupby(["n_agents", "separation_m"])["reward"]
    np.testing.assert_allclose(t5["CV (%)"], 100 * (g.std(ddof=1) / g.mean()).to_numpy())
    assert set(t5["stable?"]) <= {"yes", "no"}
    row = t5[(t5["n_agents"] == 4) & (t5["separation_m"] == 150.0)]
    assert np.isnan(row["paper mean"].iloc[0])
    # raw episode rows are aggregated the same way
    pd.testing.assert_frame_equal(plots.table_stability(episodes), t5)


def test_write_table_csv_and_markdown(tmp_path: Path) -> None:
    t5 = pd.DataFrame({"scenario": ["4 agents, sep=175"], "CV (%)": [6.512], "ok": [True]})
    csv, md = plots.write_table(t5, tmp_path / "T5_stability", title="T5")
    assert pd.read_csv(csv).shape == (1, 3)
    text = md.read_text()
    assert text.startswith("**T5**")
    assert "| scenario | CV (%) | ok |" in text and "| 4 agents, sep=175 | 6.512 | yes |" in text



def test_policy_comparison_without_hours(scenarios: pd.DataFrame) -> None:
    other = scenarios.assign(policy="maintain", los_events=scenarios["los_events"] * 2)
    fig = plots.plot_policy_comparison(pd.concat([scenarios, other]))
    assert len(fig.axes) == 1  # no action-count columns: no flight hours, one panel
    ax = fig.axes[0]
    assert len(ax.lines) == 2
    assert ax.get_xlabel() == "Number of agents N"
    assert "per episode" in ax.get_ylabel()
    with pytest.raises(ValueError, match="action-count columns"):
        plots.plot_policy_comparison(scenarios, per_flight_hour=True)


def _policy_scenarios() -> pd.DataFrame:
    """Three runs: the DQN under paper and ideal surveillance with *identical* values (one
    line would hide the other if drawn alike), and a policy that lands at once: fewest LOS
    events per episode, most per flight hour."""
    rows = []
    for policy, surv, los, steps in (("dqn", "paper", 4, 2000), ("dqn", "ideal", 4, 2000),
                                     ("landing", "paper", 1, 20)):
        for n in DENSITIES:
            for s in SEPS:
                counts = dict.fromkeys(analysis.ACTION_COUNT_COLUMNS, 0)
                counts["n_maintain"] = steps * n
                rows.append({"policy": policy, "surveillance": surv, "n_agents": n,
                             "separation_m": s, "type": "all", "episodes": 5,
                             "los_events": los * n, "collisions": 0, **counts})
    return pd.DataFrame(rows)


def test_policy_comparison_gives_twelve_runs_twelve_colours() -> None:
    """The primary study's X1 has 12 runs (3 seeds x paper / ideal / shielded + 3 baselines):
    tab10 gave dqn_s42 and maintain the same colour and marker."""
    base = _policy_scenarios()
    one = base[(base["policy"] == "dqn") & (base["surveillance"] == "paper")]
    names = [f"dqn_s{s}" for s in (42, 43, 44)] + [f"dqn_shielded_s{s}" for s in (42, 43, 44)]
    parts = [one.assign(policy=n, los_events=one["los_events"] + i)
             for i, n in enumerate(names + ["geometric", "maintain", "random"])]
    parts += [one.assign(policy=n, surveillance="ideal") for n in names[:3]]
    fig = plots.plot_policy_comparison(pd.concat(parts), dt=1.0)
    lines = fig.axes[0].lines
    assert len(lines) == 12
    colours = {tuple(np.round(plots.matplotlib.colors.to_rgb(ln.get_color()), 3))
               for ln in lines}
    assert len(colours) == 12
    assert len({ln.get_marker() for ln in lines}) == 12


def test_policy_comparison_per_episode_and_per_flight_hour() -> None:
    sc = _policy_scenarios()
    fig = plots.plot_policy_comparison(sc, dt=1.0)
    ep_ax, fh_ax = fig.axes
    assert "per episode" in ep_ax.get_ylabel() and "per flight hour" in fh_ax.get_ylabel()
    assert fh_ax.get_yscale() == "log"  # the rates span more than a factor 20
    runs = ["dqn (ideal)", "dqn (paper)", "landing (paper)"]
    for ax in (ep_ax, fh_ax):
        assert [ln.get_label() for ln in ax.lines] == runs
        # every run is drawn distinguishably: its own colour, marker and line style ...
        looks = {(tuple(np.round(plots.matplotlib.colors.to_rgb(ln.get_color()), 3)),
                  ln.get_marker(), ln.get_linestyle()) for ln in ax.lines}
        assert len(looks) == len(runs)
        # ... and equal values are not drawn on top of one another
        paths = {tuple(np.round(np.column_stack(ln.get_data()).ravel(), 6)) for ln in ax.lines}
        assert len(paths) == len(runs)
    legend = fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == runs
    # the rates: per episode the landing policy looks best, per flight hour worst
    ep = {ln.get_label(): ln.get_ydata() for ln in ep_ax.lines}
    fh = {ln.get_label(): ln.get_ydata() for ln in fh_ax.lines}
    np.testing.assert_allclose(ep["dqn (paper)"], [4 * n / 5 for n in DENSITIES])
    np.testing.assert_allclose(fh["dqn (paper)"], 4 / (2000 / 3600))  # per agent-hour
    np.testing.assert_allclose(fh["landing (paper)"], 1 / (20 / 3600))
    assert (ep["landing (paper)"] < ep["dqn (paper)"]).all()
    assert (fh["landing (paper)"] > fh["dqn (paper)"]).all()
    # the x offsets stay small: every point within a quarter of the N spacing of its N
    for ln in ep_ax.lines:
        assert np.abs(np.asarray(ln.get_xdata()) - np.array(DENSITIES)).max() <= 1.0 + 1e-9
    # same rates as the policy comparison table's los_events_per_fh (pooled over the grid)
    hours = analysis.flight_hours(sc, 1.0)
    pooled = sc.assign(h=hours).groupby(["policy", "surveillance"])[["los_events", "h"]].sum()
    np.testing.assert_allclose(pooled.loc[("landing", "paper"), "los_events"]
                               / pooled.loc[("landing", "paper"), "h"], 180.0)


# --------------------------------------------------------------------------------------------
# fit to print (issue 14 item 5)
# --------------------------------------------------------------------------------------------
def _inside_figure(fig: Figure) -> list[str]:
    """What of ``fig`` lies outside it once drawn: the tight box of every axes (its drawn
    tick labels, titles, texts and annotations), of every figure text and legend."""
    from matplotlib.transforms import Bbox

    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    frame = fig.bbox.padded(1.0)  # one pixel of rounding
    bad = []
    items = [(f"axes {ax.get_title()!r}", ax.get_tightbbox(r)) for ax in fig.axes
             if ax.get_visible()]
    items += [(f"text {t.get_text()!r}", t.get_window_extent(r)) for t in fig.texts
              if t.get_visible() and t.get_text()]
    items += [("legend", lg.get_window_extent(r)) for lg in fig.legends]
    for ax in fig.axes:  # (3-D texts report no projected extent: the axes box covers them)
        items += [(f"text {t.get_text()!r}", t.get_window_extent(r)) for t in ax.texts
                  if ax.get_visible() and ax.name != "3d" and t.get_visible() and t.get_text()]
    for name, bb in items:
        if bb is not None and Bbox.union([bb, frame]).bounds != frame.bounds:
            bad.append(name)
    return bad


def _all_figures(scenarios: pd.DataFrame, episodes: pd.DataFrame) -> dict[str, Figure]:
    events = pd.DataFrame({"n_agents": [4, 4, 8, 8, 12, 12, 24], "kind": "los",
                           "separation_m": [150.0, 150.0, 250.0, 250.0, 150.0, 350.0, 150.0],
                           "duration_s": [1, 3, 1, 5, 9, 2, 1]})
    log = pd.DataFrame({"episode": np.arange(1, 301), "reward": np.linspace(-2000, 300, 300)})
    steps = _encounter_steps()
    return {
        "F1": plots.plot_corridor(Corridor.from_local()),
        "F2": plots.plot_los_heatmap(scenarios),
        "F3": plots.plot_pareto(analysis.pareto_scores(scenarios)),
        "F5": plots.plot_encounter_trajectories(steps),
        "F6": plots.plot_encounter_speeds(steps),
        "F7": plots.plot_encounter_distance(
            analysis.encounter_steps(steps, {"episode": 2, "i": 3, "j": 7}), threshold_m=300.0),
        "F8": plots.plot_los_duration(analysis.duration_histogram(events)),
        "F9": plots.plot_training_reward(log),
        "F10": plots.plot_test_rewards(episodes, ncols=3),
        "X1": plots.plot_policy_comparison(_policy_scenarios()),
    }


LONG_STUDY = ("World literal (the first version's readings: adjacent lanes, velocity as "
              "state, persistent gamma, and a title long enough to need wrapping)")


@pytest.fixture
def study_label() -> str:
    """The label open_notebook gives a study's figures (passed to save_figure, no global)."""
    return f"study literal: {LONG_STUDY}"


def test_pdf_fonts_are_truetype_not_type3(tmp_path: Path, scenarios: pd.DataFrame,
                                          episodes: pd.DataFrame, study_label: str) -> None:
    # matplotlib writes the font dictionaries of a PDF uncompressed: a Type 3 font shows as
    # "/Subtype /Type3", an embedded TrueType (pdf.fonttype 42) as /Type0 + /CIDFontType2
    for name, fig in _all_figures(scenarios, episodes).items():
        pdf = plots.save_figure(fig, tmp_path / name, formats=("pdf",),
                                label=study_label)[0].read_bytes()
        assert b"/Type3" not in pdf, f"{name}: Type 3 font in the PDF"
        assert b"/CIDFontType2" in pdf or b"/TrueType" in pdf, f"{name}: no TrueType font"
    # the style applies at save time only: global rcParams are left as they were
    assert plots.matplotlib.rcParams["pdf.fonttype"] == plots.matplotlib.rcParamsDefault[
        "pdf.fonttype"]


def test_every_text_inside_the_figure(tmp_path: Path, scenarios: pd.DataFrame,
                                      episodes: pd.DataFrame, study_label: str) -> None:
    for name, fig in _all_figures(scenarios, episodes).items():
        plots.save_figure(fig, tmp_path / name, formats=("png",), label=study_label)
        assert not _inside_figure(fig), f"{name}: outside the figure: {_inside_figure(fig)}"
        # the study label sits in a band of its own, above every title
        r = fig.canvas.get_renderer()
        label = [t for t in fig.texts if t.get_text().startswith("study literal")]
        assert len(label) == 1, name
        lb = label[0].get_window_extent(r)
        titles = [ax.title for ax in fig.axes] + ([fig._suptitle] if fig._suptitle else [])
        for t in titles:
            if t.get_text():
                assert not lb.overlaps(t.get_window_extent(r)), f"{name}: label on {t}"
        for ax in fig.axes:
            if ax.get_visible() and ax.name != "3d":
                assert not lb.overlaps(ax.bbox), f"{name}: label on an axes"


def test_f8_totals_inside_the_axes_and_legend_outside() -> None:
    events = pd.DataFrame({"n_agents": [4, 8, 8, 16, 16, 16, 24, 24, 24, 24],
                           "separation_m": [150.0, 150.0, 150.0, 150.0, 150.0, 150.0, 175.0,
                                            175.0, 175.0, 175.0],
                           "duration_s": [1, 1, 1, 2, 3, 1, 7, 1, 1, 1], "kind": "los"})
    fig = plots.plot_los_duration(analysis.duration_histogram(events))
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    ax = fig.axes[0]
    for t in ax.texts:  # the bar totals: below the top of the axes, not over the title
        assert t.get_window_extent(r).y1 <= ax.bbox.y1, t.get_text()
    assert not ax.get_legend().get_window_extent(r).overlaps(ax.bbox)
    assert not _inside_figure(fig)


def test_f10_every_panel_has_tick_labels(episodes: pd.DataFrame) -> None:
    # 4 configurations in 3 columns: panels 2 and 3 of the first row have nothing below
    fig = plots.plot_test_rewards(episodes, ncols=3)
    fig.canvas.draw()
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 4
    for ax in visible:
        for labels in (ax.get_xticklabels(), ax.get_yticklabels()):
            shown = [t for t in labels if t.get_visible() and t.get_text()]
            assert shown, f"{ax.get_title()}: no tick labels"
    # the x label under the lowest panel of every column
    assert [bool(ax.get_xlabel()) for ax in visible] == [False, True, True, True]


def test_labelled_figures_are_deterministic(tmp_path: Path, study_label: str) -> None:
    a = plots.save_figure(plots.plot_policy_comparison(_policy_scenarios()), tmp_path / "a",
                          label=study_label)
    b = plots.save_figure(plots.plot_policy_comparison(_policy_scenarios()), tmp_path / "b",
                          label=study_label)
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]


def test_write_json_handles_numpy_and_nan(tmp_path: Path) -> None:
    import json

    p = write_json({"a": np.int64(3), "b": np.float32(0.5), "c": float("nan"),
                          "d": np.array([1, 2]), "e": (np.bool_(True),)}, tmp_path / "m.json")
    assert json.loads(p.read_text()) == {"a": 3, "b": 0.5, "c": None, "d": [1, 2], "e": [True]}


def test_action_shares_says_when_a_state_has_no_agent_steps() -> None:
    """F4 without LOS agent-steps (world v2's Pareto runs): a note instead of an empty bar."""
    import pandas as pd

    from aamrepro.presentation import plots

    rows = [{"state": "SAFE", "action_class": c, "share": v}
            for c, v in (("maintain", 0.2), ("speed", 0.8))]
    rows += [{"state": "LOS", "action_class": c, "share": float("nan")}
             for c in ("maintain", "speed")]
    fig = plots.plot_action_shares(pd.DataFrame(rows))
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert "no LOS agent-steps in these runs" in texts
    full = plots.plot_action_shares(pd.DataFrame(rows).fillna(0.5))
    assert not any(t.get_text().startswith("no ") for t in full.axes[0].texts)


def test_t2_t3_paper_columns_come_from_paper_py(monkeypatch: pytest.MonkeyPatch) -> None:
    """T2/T3's "paper" columns are generated from aamrepro.analysis.paper, not written twice."""
    from aamrepro.presentation import plots

    t3 = plots.table_hyperparameters().set_index("parameter")["paper"]
    assert t3["Learning rate"] == "1e-4" and t3["Training episodes"] == "20,000"
    assert t3["Convergence check"] == "100-ep MA, 19,990 vs 20,000, 3%"
    monkeypatch.setitem(plots.PAPER_TRAINING, "batch_size", 32)
    monkeypatch.setitem(plots.PAPER_NETWORK, "output", 14)
    assert plots.table_hyperparameters().set_index("parameter")["paper"]["Batch size"] == "32"
    t2 = plots.table_dqn_architecture().set_index("layer")["neurons (paper)"]
    assert t2["Output layer"] == 14


def test_verdict_fraction_by_hand() -> None:
    """The verdict matrix's colours (issue 21): partly reproduced seeds count half."""
    from aamrepro.presentation.plots import verdict_fraction

    assert verdict_fraction("3/3") == 1.0
    assert verdict_fraction("1/3 (2 partly)") == pytest.approx((1 + 1.0) / 3)
    assert verdict_fraction("0/3 (1 partly, 2 n/c)") == pytest.approx(0.5 / 3)
    assert verdict_fraction("reproduced") == 1.0
    assert verdict_fraction("partly reproduced") == 0.5
    assert verdict_fraction("not reproduced") == 0.0
    assert math.isnan(verdict_fraction("not comparable"))
    assert math.isnan(verdict_fraction("n/a"))


def test_verdict_matrix_picture(tmp_path: Path) -> None:
    from aamrepro.presentation.plots import plot_verdict_matrix, save_figure

    matrix = [{"id": "C1", "claim": "one collision", "short": "one collision",
               "cells": {"primary": "3/3", "literal": "reproduced"}},
              {"id": "C4", "claim": "1 s bin", "short": "1 s bin largest",
               "cells": {"primary": "not comparable", "literal": "not reproduced"}}]
    fig = plot_verdict_matrix(matrix, ["primary", "literal"])
    texts = {t.get_text() for t in fig.axes[0].texts}
    assert {"3/3", "reproduced", "n/c", "not reproduced"} <= texts
    paths = save_figure(fig, tmp_path / "verdict_matrix", label="primary")
    assert [p.suffix for p in paths] == [".png", ".pdf"] and all(p.stat().st_size for p in paths)
    with pytest.raises(ValueError, match="at least one claim"):
        plot_verdict_matrix([], ["primary"])
