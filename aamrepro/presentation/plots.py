"""Figures F1-F10 and tables T1-T5 of the paper (model §15), drawn from tidy result tables.

Every figure function takes tidy tables (the parquet schemas of ``docs/architecture.md``) or
plain arrays and returns a :class:`matplotlib.figure.Figure`. Figures are built without
``pyplot`` on the Agg canvas, so nothing here touches global matplotlib state or needs a
display; :func:`save_figure` writes PNG and PDF atomically. Table writers return a
:class:`pandas.DataFrame` and :func:`write_table` writes it as CSV and Markdown atomically.

Styling (model §15): Pareto plot with dominated points grey, safety-dominant blue,
capacity-dominant yellow and the front in red; trajectory markers circle = maintain,
triangle = speed control, star = turn (square = vertical, cross = landing); every axis label
carries its unit.
"""

from __future__ import annotations

import contextlib
import math
import textwrap
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.lines import Line2D

from aamrepro.analysis import metrics as analysis
from aamrepro.analysis.paper import PAPER_ACTIONS, PAPER_NETWORK, PAPER_T5, PAPER_TRAINING
from aamrepro.convergence import moving_average
from aamrepro.files import atomic_write
from aamrepro.sim.actions import ACTION_CLASS, ACTION_NAMES, CLASS_NAMES, N_ACTIONS, PAPER_NUMBER

__all__ = [
    "CLASS_NAMES",
    "CLASS_MARKERS",
    "PARETO_COLORS",
    "new_figure",
    "save_figure",
    "write_table",
    "to_markdown",
    "plot_corridor",
    "corridor_lanes",
    "plot_los_heatmap",
    "plot_pareto",
    "plot_action_shares",
    "plot_encounter_trajectories",
    "plot_encounter_speeds",
    "plot_encounter_distance",
    "plot_los_duration",
    "plot_training_reward",
    "plot_test_rewards",
    "plot_policy_comparison",
    "plot_verdict_matrix",
    "verdict_fraction",
    "table_action_space",
    "table_dqn_architecture",
    "table_hyperparameters",
    "table_scenario_grid",
    "table_stability",
    "scenario_label",
    "degradation_curve",
]

# --------------------------------------------------------------------------------------------
# Style
# --------------------------------------------------------------------------------------------
#: Trajectory markers (model §15: circle maintain, triangle speed, star turn).
CLASS_MARKERS: dict[str, str] = {"maintain": "o", "speed": "^", "turn": "*", "vertical": "s",
                                 "landing": "X"}
#: Pareto categories (model §15).
PARETO_COLORS: dict[str, str] = {"dominated": "#9e9e9e", "safety_dominant": "#1f77b4",
                                 "capacity_dominant": "#f2c200", "front": "#d62728"}
PARETO_LABELS: dict[str, str] = {"dominated": "dominated", "safety_dominant": "safety-dominant",
                                 "capacity_dominant": "capacity-dominant"}
AGENT_COLORS: tuple[str, str] = ("#1f77b4", "#d62728")
TYPE_COLORS: dict[str, str] = {"uav": "#1f77b4", "evtol": "#ff7f0e"}
DURATION_COLORS: tuple[str, ...] = ("#c6dbef", "#6baed6", "#2171b5", "#08306b")

_RC: dict[str, Any] = {
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 9,
    "figure.dpi": 100,
    "savefig.dpi": 200,
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
    "svg.hashsalt": "aamrepro",
}
#: The style entries matplotlib reads when a figure is saved rather than built: TrueType
#: (Type 42) fonts in PDF/PS, never Type 3 bitmaps-as-procedures (fit to print, issue 14), and
#: a fixed SVG hash salt (same bytes for the same figure).
_SAVE_RC: dict[str, Any] = {k: _RC[k] for k in ("pdf.fonttype", "ps.fonttype", "svg.hashsalt")}


@contextlib.contextmanager
def _style() -> Iterator[None]:
    """The package style (seaborn ``whitegrid``), applied only while a figure is built."""
    with matplotlib.rc_context(sns.axes_style("whitegrid")), matplotlib.rc_context(_RC):
        yield


def new_figure(figsize: tuple[float, float] = (6.4, 4.4)) -> Figure:
    """A figure on the Agg canvas (no pyplot, no global state)."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def scenario_label(n_agents: Any, separation_m: Any) -> str:
    """``"N=4, s=175 m"`` for a scenario key."""
    return f"N={int(n_agents)}, s={float(separation_m):g} m"


# --------------------------------------------------------------------------------------------
# Atomic writers
# --------------------------------------------------------------------------------------------
_LABEL_FONTSIZE = 7.0


def _add_study_label(fig: Figure, label: str) -> None:
    """Write ``label`` in a band along the top of ``fig`` that the layout keeps free.

    The label is wrapped to the figure's width; with the constrained layout of
    :func:`new_figure` the axes (and a suptitle) move down below the band, so the label never
    overlaps a title and never runs off the figure.
    """
    width_in, height_in = fig.get_size_inches()
    per_line = max(24, int(width_in * 72.0 / (0.62 * _LABEL_FONTSIZE)))
    lines = textwrap.wrap(label, per_line) or [label]
    line_h = 1.3 * _LABEL_FONTSIZE / 72.0 / height_in  # figure fraction per line
    pad = 3.0 / 72.0 / height_in
    band = len(lines) * line_h + pad
    fig.text(0.005, 1.0 - pad / 2, "\n".join(lines), ha="left", va="top",
             fontsize=_LABEL_FONTSIZE, color="0.35")
    engine = fig.get_layout_engine()
    if isinstance(engine, ConstrainedLayoutEngine):
        top = 1.0 - band
        sup = getattr(fig, "_suptitle", None)  # the constrained layout pins it to the top edge
        if sup is not None and sup.get_text():
            n = sup.get_text().count("\n") + 1
            sup.set_y(top)
            sup.set_verticalalignment("top")
            sup._autopos = False  # type: ignore[attr-defined]  # keep it below the band
            top -= n * 1.3 * sup.get_fontsize() / 72.0 / height_in + pad
        engine.set(rect=(0.0, 0.0, 1.0, top))
    fig._aamrepro_labelled = True  # type: ignore[attr-defined]


def save_figure(fig: Figure, path_stem: str | Path, formats: Sequence[str] = ("png", "pdf"),
                dpi: int = 200, *, label: str = "") -> list[Path]:
    """Write ``fig`` as ``<path_stem>.png`` and ``.pdf`` atomically; return the paths.

    Metadata that changes from run to run (creation date, software version) is left out, so
    the same figure gives the same bytes. ``label`` (a study's, from
    :func:`aamrepro.orchestration.prologue.open_notebook`) is written in the figure's top-left
    corner, so a figure never passes for another study's.
    """
    if label and not getattr(fig, "_aamrepro_labelled", False):
        _add_study_label(fig, label)
    stem = Path(path_stem)
    if stem.suffix.lower() in {".png", ".pdf"}:
        stem = stem.with_suffix("")
    written: list[Path] = []
    for fmt in formats:
        target = stem.with_name(stem.name + "." + fmt)
        meta: dict[str, Any] = {"Software": None} if fmt == "png" else {}
        if fmt == "pdf":
            meta = {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None}

        def _write(tmp: str, fmt: str = fmt, meta: dict[str, Any] = meta) -> None:
            with matplotlib.rc_context(_SAVE_RC):  # read at save time, not when built
                fig.savefig(tmp, format=fmt, dpi=dpi, metadata=meta)

        atomic_write(target, _write)
        written.append(target)
    return written


def _md_cell(value: Any, float_format: str) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (float, np.floating)):
        return "" if math.isnan(float(value)) else format(float(value), float_format)
    return str(value).replace("|", "\\|").replace("\n", " ")


def to_markdown(df: pd.DataFrame, float_format: str = ".4g", title: str | None = None) -> str:
    """A GitHub-flavoured Markdown table of ``df`` (its index is dropped)."""
    cols = [str(c) for c in df.columns]
    lines = []
    if title:
        lines += [f"**{title}**", ""]
    lines.append("| " + " | ".join(cols) + " |")
    aligns = ["---:" if pd.api.types.is_numeric_dtype(df[c]) and not pd.api.types.is_bool_dtype(
        df[c]) else ":---" for c in df.columns]
    lines.append("|" + "|".join(aligns) + "|")
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_md_cell(v, float_format) for v in row) + " |")
    return "\n".join(lines) + "\n"


def write_table(df: pd.DataFrame, path_stem: str | Path, *, title: str | None = None,
                float_format: str = ".4g") -> list[Path]:
    """Write ``df`` as ``<path_stem>.csv`` and ``<path_stem>.md`` atomically; return the paths."""
    stem = Path(path_stem)
    if stem.suffix.lower() in {".csv", ".md"}:
        stem = stem.with_suffix("")
    csv_path = stem.with_name(stem.name + ".csv")
    md_path = stem.with_name(stem.name + ".md")
    atomic_write(csv_path, lambda tmp: df.to_csv(tmp, index=False))
    text = to_markdown(df, float_format=float_format, title=title)
    atomic_write(md_path, lambda tmp: Path(tmp).write_text(text))
    return [csv_path, md_path]


# --------------------------------------------------------------------------------------------
# F1 corridor
# --------------------------------------------------------------------------------------------
# Corner order of :meth:`aamrepro.sim.corridor.Corridor.corners`: for l in (0, L) for w in (-, +)
# for h in (-, +); the six faces of the prism in that order.
_BOX_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5), (0, 1, 5, 4), (2, 3, 7, 6))


def _box_corners(entry: np.ndarray, exit_: np.ndarray, width: float, height: float) -> np.ndarray:
    """The 8 corners of a lane prism from its entry/exit centre points (model §2 lane frame).

    Same order as :meth:`aamrepro.sim.corridor.Corridor.corners`.
    """
    d = (exit_ - entry) / np.linalg.norm(exit_ - entry)
    u = np.array([0.0, 0.0, 1.0])
    s = np.cross(d, u)
    s = s / np.linalg.norm(s)
    hw, hh = width / 2.0, height / 2.0
    face = [(-hw, -hh), (-hw, hh), (hw, -hh), (hw, hh)]
    return np.array([p + a * s + b * u for p in (entry, exit_) for a, b in face])


def corridor_lanes(corridor: Any) -> list[dict[str, Any]]:
    """The eight lanes of an :class:`aamrepro.sim.corridor.Corridor` as :func:`plot_corridor`
    input."""
    from aamrepro.sim.core import TYPE_NAMES  # loaded only here: the caller has a Corridor
    from aamrepro.sim.corridor import LANE_NAMES

    return [{"name": lane, "layer": layer, "corners": corridor.corners(t, k)}
            for t, layer in enumerate(TYPE_NAMES) for k, lane in enumerate(LANE_NAMES)]


def plot_corridor(lanes: Any, *, aircraft: pd.DataFrame | None = None,
                  title: str | None = None, vertical_exaggeration: float = 2.0) -> Figure:
    """F1: the corridor's eight lane prisms in 3-D.

    ``lanes``: an :class:`aamrepro.sim.corridor.Corridor`, or one mapping per lane with ``name``
    (e.g. ``"cruise_A"``), ``layer`` (``"uav"`` / ``"evtol"``) and either ``corners``
    (8 x 3, m, in :meth:`~aamrepro.sim.corridor.Corridor.corners` order: the lane's own entry face
    first) or ``entry``/``exit`` (3-vectors, m, centreline end points) with
    ``width``/``height`` (m). An arrow at each lane's entry shows its direction of travel.
    ``aircraft`` (optional; columns ``x``, ``y``, ``z`` in m and ``type``) is drawn as points,
    for example an episode's initial traffic. The axes are not to scale.
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    if hasattr(lanes, "corners"):
        lanes = corridor_lanes(lanes)

    with _style():
        fig = new_figure((8.0, 6.4))
        ax = fig.add_subplot(projection="3d")
        allc = []
        for lane in lanes:
            if "corners" in lane:
                corners = np.asarray(lane["corners"], dtype=float).reshape(8, 3)
            else:
                corners = _box_corners(np.asarray(lane["entry"], float),
                                       np.asarray(lane["exit"], float),
                                       float(lane["width"]), float(lane["height"]))
            allc.append(corners)
            layer = str(lane.get("layer", "uav"))
            name = str(lane.get("name", ""))
            passing = "passing" in name
            color = TYPE_COLORS.get(layer, "#7f7f7f")
            faces = [[corners[i] for i in f] for f in _BOX_FACES]
            ax.add_collection3d(Poly3DCollection(faces, facecolor=color,
                                                 alpha=0.10 if passing else 0.25,
                                                 edgecolor=color, linewidth=0.6))
            entry_c = corners[:4].mean(axis=0)
            exit_c = corners[4:].mean(axis=0)
            vec = (exit_c - entry_c) * 0.25
            ax.quiver(*entry_c, *vec, color=color, arrow_length_ratio=0.3, linewidth=1.2)
            ax.text(*(corners[4:].mean(axis=0) + np.array([0.0, 0.0, 40.0])),
                    name.replace("_", " "), fontsize=7, color="0.2")
        handles = [Line2D([], [], color=TYPE_COLORS["uav"], lw=6, alpha=0.5,
                          label="UAV layer lanes"),
                   Line2D([], [], color=TYPE_COLORS["evtol"], lw=6, alpha=0.5,
                          label="eVTOL layer lanes")]
        if aircraft is not None and len(aircraft):
            for typ, marker in (("uav", "o"), ("evtol", "^")):
                sub = aircraft[aircraft["type"].astype(str) == typ]
                if len(sub):
                    ax.scatter(sub["x"], sub["y"], sub["z"], marker=marker, s=22,
                               color=TYPE_COLORS[typ], edgecolor="0.1", linewidth=0.5,
                               depthshade=False)
                    handles.append(Line2D([], [], ls="", marker=marker, color=TYPE_COLORS[typ],
                                          markeredgecolor="0.1",
                                          label=f"{'UAV' if typ == 'uav' else 'eVTOL'} "
                                                f"aircraft ({len(sub)})"))
        pts = np.concatenate(allc) if allc else np.zeros((1, 3))
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        span = np.maximum(hi - lo, 1.0)
        ax.set_xlim(lo[0] - 0.1 * span[0], hi[0] + 0.1 * span[0])
        ax.set_ylim(lo[1] - 0.02 * span[1], hi[1] + 0.02 * span[1])
        ax.set_zlim(0.0, hi[2] + 0.15 * span[2])
        xy = max(span[0], span[1])
        ax.set_box_aspect((max(span[0] / xy, 0.35), span[1] / xy,
                           min(1.0, vertical_exaggeration * (hi[2] + 0.15 * span[2]) / xy)))
        ax.set_xlabel("East x (m)")
        ax.set_ylabel("North y (m)")
        ax.set_zlabel("Altitude z (m)")
        ax.legend(handles=handles, loc="upper left")
        ax.set_title(title or "Structured air corridor: two layers x four lanes (not to scale)")
        ax.view_init(elev=22, azim=-60)
    return fig


# --------------------------------------------------------------------------------------------
# F2 LOS heat map
# --------------------------------------------------------------------------------------------
def _select(df: pd.DataFrame, **keys: Any) -> pd.DataFrame:
    out = df
    for k, v in keys.items():
        if v is not None and k in out.columns:
            out = out[out[k] == v]
    return out


def plot_los_heatmap(scenarios: pd.DataFrame, *, value: str = "los_events",
                     per_episode: bool = True, policy: str | None = None,
                     surveillance: str | None = None, type_: str = "all",
                     title: str | None = None) -> Figure:
    """F2: ``value`` (LOS pair events by default) over the N x s grid, one cell per scenario.

    ``scenarios`` is the ``scenarios.parquet`` table of one grid (filter it, or give
    ``policy`` / ``surveillance``); the grid comes from
    :func:`aamrepro.analysis.metrics.scenario_grid` on the ``type == type_`` rows.
    ``per_episode`` (default) shows the mean per episode, otherwise the total over all
    episodes of the scenario.
    """
    df = _select(scenarios, policy=policy, surveillance=surveillance)
    if df.empty:
        raise ValueError("no scenario rows left after filtering")
    grid = analysis.scenario_grid(df, column=value, per_episode=per_episode, type_=type_)
    grid = grid.sort_index().sort_index(axis=1)
    grid.columns = [f"{c:g}" for c in grid.columns]
    rows = df[df["type"] == type_] if "type" in df.columns else df
    n_ep = int(rows["episodes"].max()) if "episodes" in rows.columns else None
    unit = "mean per episode" if per_episode else (
        f"total over {n_ep} episodes" if n_ep is not None else "total")
    what = "LOS events" if value == "los_events" else value.replace("_", " ")
    with _style():
        fig = new_figure((8.0, 5.6))
        ax = fig.add_subplot()
        vals = grid.to_numpy(dtype=float)
        integral = np.allclose(vals[np.isfinite(vals)], np.round(vals[np.isfinite(vals)]))
        sns.heatmap(grid, ax=ax, annot=True, fmt=".0f" if integral else ".1f", cmap="rocket_r",
                    linewidths=0.5, annot_kws={"fontsize": 7},
                    cbar_kws={"label": f"{what} ({unit})"})
        ax.invert_yaxis()
        ax.tick_params(axis="y", labelrotation=0)
        ax.set_xlabel("Minimum-separation threshold s (m)")
        ax.set_ylabel("Number of agents N")
        ax.set_title(title or f"{what[0].upper() + what[1:]} over the testing grid")
    return fig


def verdict_fraction(cell: str) -> float:
    """How much of a verdict-matrix cell (the report's ``matrix[i]["cells"][study]``) is
    reproduced, for its colour: ``k/n (p partly, ...)`` counts a partly reproduced seed as a
    half, ``reproduced`` 1, ``partly reproduced`` 0.5, ``not reproduced`` 0; NaN for ``not
    comparable`` and ``n/a`` (drawn grey)."""
    text = str(cell).strip()
    words = {"reproduced": 1.0, "partly reproduced": 0.5, "not reproduced": 0.0}
    if text in words:
        return words[text]
    head, _, rest = text.partition(" ")
    k, slash, n = head.partition("/")
    if not slash or not k.isdigit() or not n.isdigit() or int(n) == 0:
        return math.nan
    partly = 0
    for part in rest.strip("()").split(","):
        bits = part.split()
        if len(bits) == 2 and bits[1] == "partly" and bits[0].isdigit():
            partly = int(bits[0])
    return (int(k) + 0.5 * partly) / int(n)


def plot_verdict_matrix(matrix: Sequence[dict[str, Any]], studies: Sequence[str], *,
                        title: str | None = None) -> Figure:
    """The claims x studies verdict matrix of the report as a picture (README; issue 21):
    one row per claim (its short name), one column per study, the report's cell text written
    in each cell and coloured by :func:`verdict_fraction` (grey: not comparable)."""
    if not matrix or not studies:
        raise ValueError("the verdict matrix needs at least one claim and one study")
    rows = [textwrap.shorten(f"{r['id']} {r.get('short') or r['claim']}", 34, placeholder="...")
            for r in matrix]
    text = np.array([[str(r["cells"][s]) for s in studies] for r in matrix], dtype=object)
    frac = np.vectorize(verdict_fraction, otypes=[float])(text)
    with _style():
        fig = new_figure((3.4 + 1.5 * len(studies), 1.2 + 0.32 * len(rows)))
        ax = fig.add_subplot()
        cmap = matplotlib.colormaps["RdYlGn"].with_extremes(bad="#d9d9d9")
        ax.imshow(np.ma.masked_invalid(frac), cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto")
        for (i, j), cell in np.ndenumerate(text):
            dark = np.isfinite(frac[i, j]) and not 0.2 < frac[i, j] < 0.8
            ax.text(j, i, cell if cell != "not comparable" else "n/c", ha="center",
                    va="center", fontsize=7, color="white" if dark else "black")
        ax.grid(False)
        ax.set_xticks(range(len(studies)), [f"{s}" for s in studies])
        ax.set_yticks(range(len(rows)), rows)
        ax.tick_params(length=0)
        ax.xaxis.tick_top()
        ax.set_title(title or "Claims C1-C12: reproduced in k of n seeds\n(green), not (red), "
                     "not comparable (grey)", fontsize=8)
    return fig


# --------------------------------------------------------------------------------------------
# F3 Pareto
# --------------------------------------------------------------------------------------------
def plot_pareto(pareto: pd.DataFrame, *, safety: str = "safety",
                capacity: str = "capacity", optimal: str = "pareto",
                category: str = "label", annotate: bool = True,
                title: str | None = None) -> Figure:
    """F3: safety score (x) against capacity score (y) for every scenario.

    ``pareto``: one grid of :func:`aamrepro.analysis.metrics.pareto_scores` (``n_agents``,
    ``separation_m``, ``safety``, ``capacity``, boolean ``pareto`` and ``label`` in
    ``dominated`` / ``safety_dominant`` / ``capacity_dominant``; a missing ``label`` is
    computed with :func:`aamrepro.analysis.metrics.pareto_labels`).
    Dominated points are grey, safety-dominant blue, capacity-dominant yellow, and the front
    (Pareto-optimal points joined in order of safety) red.
    """
    df = pareto.copy()
    if category not in df.columns:
        df[category] = analysis.pareto_labels(df[capacity], df[safety], df[optimal])
    with _style():
        fig = new_figure((7.0, 5.4))
        ax = fig.add_subplot()
        for cat in ("dominated", "safety_dominant", "capacity_dominant"):
            sub = df[df[category] == cat]
            if sub.empty:
                continue
            ax.scatter(sub[safety], sub[capacity], s=36 if cat == "dominated" else 70,
                       color=PARETO_COLORS[cat], edgecolor="0.25", linewidth=0.5,
                       label=PARETO_LABELS[cat], zorder=3 if cat == "dominated" else 4)
        front = df[df[optimal].astype(bool)].sort_values([safety, capacity],
                                                         ascending=[True, False])
        if not front.empty:
            ax.plot(front[safety], front[capacity], color=PARETO_COLORS["front"], lw=1.8,
                    zorder=2, label="Pareto front")
            if annotate and {"n_agents", "separation_m"} <= set(front.columns):
                for _, r in front.iterrows():
                    ax.annotate(f"({int(r['n_agents'])}, {r['separation_m']:g})",
                                (r[safety], r[capacity]), textcoords="offset points",
                                xytext=(6, 4), fontsize=8, color="0.15")
        ax.set_xlabel("Safety score (1 = fewest weighted LOS events; dimensionless)")
        ax.set_ylabel("Capacity score (N / max N; dimensionless)")
        ax.set_title(title or "Pareto analysis of the testing scenarios")
        ax.legend(loc="lower left")
    return fig


# --------------------------------------------------------------------------------------------
# F4 action shares
# --------------------------------------------------------------------------------------------
def plot_action_shares(shares: pd.DataFrame, *, state: str = "state",
                       action_class: str = "action_class", share: str = "share",
                       title: str | None = None) -> Figure:
    """F4: share of each action class in SAFE and in LOS agent-steps (grouped bars, %).

    ``shares``: tidy rows ``state`` (``SAFE`` / ``LOS``), ``action_class`` (name), ``share``
    (a fraction in [0, 1] summing to 1 within a state; percentages > 1 are accepted as is).
    """
    df = shares.copy()
    df[state] = df[state].astype(str).str.upper()
    if df[share].max() <= 1.0 + 1e-9:
        df[share] = 100.0 * df[share]
    order = [c for c in CLASS_NAMES if c in set(df[action_class])] + sorted(
        set(df[action_class]) - set(CLASS_NAMES))
    states = [s for s in ("SAFE", "LOS") if s in set(df[state])]
    with _style():
        fig = new_figure((7.0, 4.6))
        ax = fig.add_subplot()
        sns.barplot(data=df, x=action_class, y=share, hue=state, order=order, hue_order=states,
                    palette={"SAFE": "#4c9be8", "LOS": "#e8574c"}, ax=ax, errorbar=None)
        for cont in ax.containers:
            ax.bar_label(cont, fmt="%.0f%%", fontsize=8, padding=1)
        ax.set_xlabel("Action class")
        ax.set_ylabel("Share of agent-steps (%)")
        ax.set_ylim(0, max(100.0, float(df[share].max()) * 1.1))
        ax.legend(title="State")
        empty = [s for s in ("SAFE", "LOS") if not (df[state] == s).any()
                 or not np.nansum(df.loc[df[state] == s, share].to_numpy(dtype=float))]
        if empty:  # say so rather than draw a legend entry without bars
            ax.text(0.5, 0.6, f"no {' or '.join(empty)} agent-steps in these runs",
                    transform=ax.transAxes, ha="center", va="center", fontsize=10,
                    color="0.3")
        ax.set_title(title or "Action shares in SAFE and LOS states")
    return fig


# --------------------------------------------------------------------------------------------
# F5-F7 two-agent encounter
# --------------------------------------------------------------------------------------------
def _class_name(values: pd.Series) -> pd.Series:
    if pd.api.types.is_numeric_dtype(values):
        return values.astype(int).map(lambda i: CLASS_NAMES[i] if 0 <= i < len(CLASS_NAMES)
                                      else str(i))
    return values.astype(str)


def _agents(steps: pd.DataFrame, agent: str) -> list[Any]:
    agents = list(pd.unique(steps[agent]))
    if len(agents) != 2:
        raise ValueError(f"an encounter needs exactly two agents, got {agents}")
    return agents


def _class_legend(ax: Any, classes: Sequence[str], agents: Sequence[str],
                  loc: str = "best") -> None:
    handles = [Line2D([], [], color=c, lw=2, label=a) for a, c in zip(agents, AGENT_COLORS)]
    handles += [Line2D([], [], ls="", marker=CLASS_MARKERS.get(k, "o"), color="0.3",
                       markersize=9 if k == "turn" else 7, label=k) for k in classes]
    ax.legend(handles=handles, loc=loc, fontsize=8)


def _agent_labels(agents: Sequence[Any], labels: Sequence[str] | None) -> list[str]:
    if labels is not None:
        return list(labels)
    return [f"Agent {chr(65 + k)} (#{a})" for k, a in enumerate(agents)]


def _class_scatter(ax: Any, x: pd.Series, y: pd.Series, cls: pd.Series, color: Any,
                   seen: list[str]) -> None:
    """One marker per step by action class (model §15: circle maintain, triangle speed, star
    turn), classes in CLASS_NAMES order; appends newly drawn classes to ``seen`` (legend)."""
    present = set(cls)
    for k in [c for c in CLASS_NAMES if c in present] + sorted(present - set(CLASS_NAMES)):
        m = (cls == k).to_numpy()
        ax.scatter(x.to_numpy()[m], y.to_numpy()[m], marker=CLASS_MARKERS.get(k, "o"),
                   s=90 if k == "turn" else 36, color=color, edgecolor="0.15", linewidth=0.4,
                   zorder=3)
        if k not in seen:
            seen.append(k)


def plot_encounter_trajectories(steps: pd.DataFrame, *, agent: str = "agent",
                                action_class: str = "action_class",
                                labels: Sequence[str] | None = None,
                                title: str | None = None) -> Figure:
    """F5: the two agents' ground tracks (x, y) with one marker per step by action class
    (circle maintain, triangle speed control, star turn).

    ``steps``: ``steps.parquet`` rows of one episode and exactly two agents (``t``, ``x``,
    ``y``, ``action_class`` as class index or name).
    """
    agents = _agents(steps, agent)
    names = _agent_labels(agents, labels)
    with _style():
        fig = new_figure((6.0, 6.4))
        ax = fig.add_subplot()
        seen: list[str] = []
        for a, color in zip(agents, AGENT_COLORS):
            sub = steps[steps[agent] == a].sort_values("t")
            ax.plot(sub["x"], sub["y"], color=color, lw=1.2, alpha=0.8)
            _class_scatter(ax, sub["x"], sub["y"], _class_name(sub[action_class]), color, seen)
        ax.set_xlabel("East x (m)")
        ax.set_ylabel("North y (m)")
        _class_legend(ax, seen, names)
        ax.set_title(title or "Two-agent LOS encounter: trajectories")
    return fig


def plot_encounter_speeds(steps: pd.DataFrame, *, agent: str = "agent",
                          action_class: str = "action_class",
                          labels: Sequence[str] | None = None,
                          title: str | None = None) -> Figure:
    """F6: the two agents' speeds |v| (m/s) over time, markers by selected action class."""
    agents = _agents(steps, agent)
    names = _agent_labels(agents, labels)
    with _style():
        fig = new_figure((7.0, 4.4))
        ax = fig.add_subplot()
        seen: list[str] = []
        for a, color in zip(agents, AGENT_COLORS):
            sub = steps[steps[agent] == a].sort_values("t")
            speed = np.sqrt(sub["vx"] ** 2 + sub["vy"] ** 2 + sub["vz"] ** 2)
            ax.plot(sub["t"], speed, color=color, lw=1.2)
            _class_scatter(ax, sub["t"], speed, _class_name(sub[action_class]), color, seen)
        ax.set_xlabel("Time step t (s)")
        ax.set_ylabel("Speed |v| (m/s)")
        _class_legend(ax, seen, names)
        ax.set_title(title or "Two-agent LOS encounter: speeds and selected actions")
    return fig


def plot_encounter_distance(distance: pd.DataFrame, *, threshold_m: float,
                            collision_m: float = 10.0, title: str | None = None) -> Figure:
    """F7: pairwise distance (m) over time with the LOS threshold and collision lines.

    ``distance``: columns ``t`` (s) and ``distance_m``, or the output of
    :func:`aamrepro.analysis.metrics.encounter_steps` (its ``pair_distance_m``, one value per
    ``t``).
    """
    if "distance_m" not in distance.columns:
        distance = (distance[["t", "pair_distance_m"]].dropna().drop_duplicates("t")
                    .rename(columns={"pair_distance_m": "distance_m"}))
    distance = distance.sort_values("t")
    with _style():
        fig = new_figure((7.0, 4.4))
        ax = fig.add_subplot()
        ax.plot(distance["t"], distance["distance_m"], color="0.15", lw=1.8, marker="o",
                markersize=3, label="pairwise distance")
        ax.axhline(threshold_m, color="#ff7f0e", ls="--", lw=1.4,
                   label=f"minimum separation D_min = {threshold_m:g} m")
        ax.axhline(collision_m, color="#d62728", ls=":", lw=1.4,
                   label=f"collision threshold D_col = {collision_m:g} m")
        los = distance["distance_m"] < threshold_m
        if los.any():
            ax.fill_between(distance["t"], 0, threshold_m, where=los.to_numpy(),
                            color="#ff7f0e", alpha=0.08, step="mid", label="in LOS")
        ax.set_ylim(0, max(float(distance["distance_m"].max()), threshold_m) * 1.12)
        ax.set_xlabel("Time step t (s)")
        ax.set_ylabel("Pairwise distance (m)")
        ax.legend(loc="best")
        ax.set_title(title or "Two-agent LOS encounter: pairwise distance")
    return fig


# --------------------------------------------------------------------------------------------
# F8 LOS duration bins
# --------------------------------------------------------------------------------------------
def plot_los_duration(hist: pd.DataFrame, *, labels: Sequence[str] | None = None,
                      title: str | None = None) -> Figure:
    """F8: LOS events per configuration as stacked bars split by duration bin.

    ``hist``: :func:`aamrepro.analysis.metrics.duration_histogram` output, one row per configuration
    (``n_agents``, ``separation_m``) with one count column per bin label (``1 s``, ``2-3 s``,
    ``4-5 s``, ``>5 s``; pass ``labels`` for other bins). Bar height = all LOS events of the
    configuration.
    """
    labels = list(labels) if labels is not None else analysis.duration_bin_labels()
    df = hist.sort_values(["n_agents", "separation_m"]).reset_index(drop=True)
    names = [scenario_label(n, s) for n, s in zip(df["n_agents"], df["separation_m"])]
    colors = list(DURATION_COLORS) if len(labels) <= len(DURATION_COLORS) else \
        sns.color_palette("Blues", len(labels))
    with _style():
        fig = new_figure((7.6, 4.8))
        ax = fig.add_subplot()
        bottom = np.zeros(len(df))
        x = np.arange(len(df))
        for k, b in enumerate(labels):
            vals = df[b].to_numpy(dtype=float)
            ax.bar(x, vals, bottom=bottom, color=colors[k], edgecolor="0.3", linewidth=0.4,
                   label=str(b))
            bottom += vals
        for xi, tot in zip(x, bottom):
            ax.annotate(f"{tot:.0f}", (xi, tot), xytext=(0, 2), textcoords="offset points",
                        ha="center", va="bottom", fontsize=8)
        # head room for the totals above the tallest bar; labels rotated about their right
        # end, and the legend outside the axes, so that nothing is clipped or hidden
        top = float(bottom.max()) if len(bottom) else 0.0
        ax.set_ylim(0.0, top * 1.12 if top > 0 else 1.0)
        ax.set_xticks(x, names, rotation=30, ha="right", rotation_mode="anchor")
        ax.set_xlabel("Traffic configuration (number of agents N, threshold s)")
        ax.set_ylabel("LOS events (count)")
        ax.legend(title="LOS duration", loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  borderaxespad=0.0)
        ax.set_title(title or "LOS-event frequency and duration")
    return fig


# --------------------------------------------------------------------------------------------
# F9, F10 rewards
# --------------------------------------------------------------------------------------------
def plot_training_reward(log: pd.DataFrame, *, episode: str = "episode", reward: str = "reward",
                         window: int = 100, title: str | None = None) -> Figure:
    """F9: the per-episode training reward (summed over agents and steps) and its
    ``window``-episode moving average."""
    df = log.sort_values(episode)
    ma = moving_average(df[reward].to_numpy(float), window)
    with _style():
        fig = new_figure((7.6, 4.4))
        ax = fig.add_subplot()
        ax.plot(df[episode], df[reward], color="#9ecae1", lw=0.6, alpha=0.8,
                label="episode reward")
        ax.plot(df[episode], ma, color="#08519c", lw=2.0,
                label=f"{window}-episode moving average")
        ax.axhline(0.0, color="0.4", lw=0.8, ls=":")
        ax.set_xlabel("Training episode")
        ax.set_ylabel("Total episode reward (sum over agents and steps)")
        ax.legend(loc="lower right")
        ax.set_title(title or f"Training reward over {len(df):,} episodes")
    return fig


def plot_test_rewards(episodes: pd.DataFrame, *, configs: Sequence[tuple[int, float]] | None
                      = None, reward: str = "reward", window: int = 5, ncols: int = 3,
                      title: str | None = None) -> Figure:
    """F10: testing reward of every episode and its ``window``-episode moving average, one
    panel per configuration (``n_agents``, ``separation_m``), e.g. the Pareto set.

    ``episodes``: the ``episodes.parquet`` table; ``configs`` picks and orders the panels
    (default: every configuration in the table).
    """
    if configs is None:
        keys = episodes[["n_agents", "separation_m"]].drop_duplicates().sort_values(
            ["n_agents", "separation_m"])
        configs = [(int(n), float(s)) for n, s in keys.itertuples(index=False)]
    configs = list(configs)
    if not configs:
        raise ValueError("no configuration to plot")
    ncols = max(1, min(ncols, len(configs)))
    nrows = math.ceil(len(configs) / ncols)
    with _style():
        fig = new_figure((3.4 * ncols + 0.6, 2.7 * nrows + 0.6))
        axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True)
        for k, (n, s) in enumerate(configs):
            ax = axes[k // ncols][k % ncols]
            sub = episodes[(episodes["n_agents"] == n) &
                           np.isclose(episodes["separation_m"], s)].sort_values("episode")
            ep = sub["episode"].to_numpy() + (1 if sub["episode"].min() == 0 else 0)
            ax.plot(ep, sub[reward], color="#9ecae1", marker="o", markersize=2.5, lw=0.8,
                    label="episode reward")
            ax.plot(ep, moving_average(sub[reward].to_numpy(float), window),
                    color="#08519c",
                    lw=1.8, label=f"{window}-episode moving average")
            ax.set_title(scenario_label(n, s), fontsize=10)
            # every panel keeps its own tick labels (shared axes would hide those of a panel
            # whose neighbour below is empty)
            ax.tick_params(labelbottom=True, labelleft=True)
            if k % ncols == 0:
                ax.set_ylabel("Episode reward")
            if k + ncols >= len(configs):  # the lowest panel of its column
                ax.set_xlabel("Test episode")
        for k in range(len(configs), nrows * ncols):
            axes[k // ncols][k % ncols].set_visible(False)
        handles, labels = axes[0][0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize=8)
        fig.suptitle(title or "Testing reward over repeated episodes")
    return fig


#: Markers of the runs of :func:`plot_policy_comparison`: with the colours of
#: :func:`_run_styles` (tab10, or tab20 dark then light tones beyond 10 runs), every run of up to
#: 13 gets its own colour and marker.
_RUN_MARKERS: tuple[str, ...] = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h", "*", "p", "d")
_RUN_STYLES: dict[str, str] = {"paper": "-", "ideal": "--"}


def _run_styles(runs: Sequence[str]) -> dict[str, dict[str, Any]]:
    """A distinct (colour, marker, line style) per run: colour and marker by position in
    ``runs``, dashed lines for ideal surveillance. Up to 10 runs take tab10; more (3 seeds x
    paper / ideal / shielded + 3 baselines = 12) take tab20's dark tones, then its light ones,
    so that no two runs share a colour (tab10 alone repeated the first runs' colours)."""
    n = len(runs)
    if n <= 10:
        palette = sns.color_palette("tab10", 10)
    elif n <= 20:
        tab20 = sns.color_palette("tab20", 20)
        palette = tab20[0::2] + tab20[1::2]
    else:
        palette = sns.color_palette("husl", n)
    out: dict[str, dict[str, Any]] = {}
    for i, run in enumerate(runs):
        surv = run.rsplit("(", 1)[-1].rstrip(")") if "(" in run else ""
        out[run] = {"color": palette[i % len(palette)],
                    "marker": _RUN_MARKERS[i % len(_RUN_MARKERS)],
                    # every other run's markers open, so a marker under another still shows
                    "markerfacecolor": "none" if i % 2 else palette[i % len(palette)],
                    "markeredgewidth": 1.4,
                    "linestyle": _RUN_STYLES.get(surv, "-")}
    return out


def plot_policy_comparison(scenarios: pd.DataFrame, *, value: str = "los_events",
                           dt: float = 1.0, per_flight_hour: bool | None = None,
                           title: str | None = None) -> Figure:
    """X1: policies side by side (DQN, baselines, DQN under ideal surveillance) against N,
    one line per policy x surveillance: (a) mean ``value`` per episode (averaged over the
    thresholds s), (b) ``value`` per flight hour (pooled over s).

    Policies that land aircraft early fly fewer hours, so a rate per episode flatters them:
    panel (b) divides by the hours flown (:func:`aamrepro.analysis.metrics.flight_hours`, time
    step ``dt`` in s; log scale when the rates span more than a factor 20). It needs the
    action-count columns of the tables; ``per_flight_hour`` (default: when they are there)
    forces or drops it. Every run has its own colour, marker and line style (dashed: ideal
    surveillance), and the runs are offset slightly along N so that equal values do not hide
    one another.

    ``scenarios``: concatenated ``scenarios.parquet`` tables of several runs (``type ==
    "all"`` rows are used).
    """
    df = scenarios[scenarios["type"] == "all"] if "type" in scenarios.columns else scenarios
    has_fh = set(analysis.ACTION_COUNT_COLUMNS) <= set(df.columns)
    if per_flight_hour is None:
        per_flight_hour = has_fh
    if per_flight_hour and not has_fh:
        raise ValueError("per_flight_hour needs the action-count columns "
                         f"{list(analysis.ACTION_COUNT_COLUMNS)}")
    df = df.assign(per_ep=df[value] / df["episodes"],
                   run=df["policy"].astype(str) + " (" + df["surveillance"].astype(str) + ")")
    if per_flight_hour:
        df = df.assign(fh=analysis.flight_hours(df, dt))
    g = df.groupby(["run", "n_agents"], sort=True)["per_ep"].mean().reset_index()
    runs = sorted(g["run"].unique())
    styles = _run_styles(runs)
    ns = np.sort(g["n_agents"].unique()).astype(float)
    step = float(np.diff(ns).min()) if len(ns) > 1 else 1.0
    gap = 0.25 * step / max(len(runs) - 1, 1)  # all runs within a quarter of the N spacing
    offsets = {run: (i - (len(runs) - 1) / 2.0) * gap for i, run in enumerate(runs)}
    what = "LOS events" if value == "los_events" else value.replace("_", " ")
    with _style():
        fig = new_figure((12.4, 4.8) if per_flight_hour else (8.4, 4.6))
        axes = list(np.atleast_1d(fig.subplots(1, 2 if per_flight_hour else 1)))
        for run in runs:
            sub = g[g["run"] == run]
            axes[0].plot(sub["n_agents"] + offsets[run], sub["per_ep"], lw=1.5, ms=6,
                         alpha=0.9, label=run, **styles[run])
        axes[0].set_ylabel(f"{what} per episode (mean over s)")
        axes[0].set_title("(a) per episode")
        if per_flight_hour:
            h = df.groupby(["run", "n_agents"], sort=True)[[value, "fh"]].sum().reset_index()
            h["per_fh"] = np.where(h["fh"] > 0, h[value] / h["fh"].where(h["fh"] > 0, 1.0),
                                   np.nan)
            for run in runs:
                sub = h[h["run"] == run]
                axes[1].plot(sub["n_agents"] + offsets[run], sub["per_fh"], lw=1.5, ms=6,
                             alpha=0.9, label=run, **styles[run])
            pos = h["per_fh"][np.isfinite(h["per_fh"]) & (h["per_fh"] > 0)]
            log = len(pos) > 0 and float(pos.max()) > 20.0 * float(pos.min())
            if log:
                axes[1].set_yscale("log")
            axes[1].set_ylabel(f"{what} per flight hour (pooled over s"
                               f"{'; log scale' if log else ''})")
            axes[1].set_title("(b) per flight hour (policies fly different amounts)")
        for ax in axes:
            ax.set_xticks(ns, [f"{n:g}" for n in ns])
            ax.set_xlabel("Number of agents N")
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, title="policy (surveillance)", loc="outside right upper")
        text = title or f"{what[0].upper() + what[1:]}: DQN against baselines"
        if per_flight_hour:
            fig.suptitle(text)
        else:
            axes[0].set_title(text)
    return fig


# --------------------------------------------------------------------------------------------
# Tables T1-T5
# --------------------------------------------------------------------------------------------
def table_action_space(cfg: Any = None) -> pd.DataFrame:
    """T1: the 14 actions with the code index (0-13), the paper's number (1-14, model X2),
    the paper's description, the action class and its effect under ``cfg`` (a Config)."""
    from aamrepro.config import Config

    cfg = cfg if cfg is not None else Config()
    env = cfg.env
    names, classes, class_names = ACTION_NAMES, [int(c) for c in ACTION_CLASS], CLASS_NAMES
    rates = env.dynamics.speed_rates
    effects = [
        "keep heading and speed",
        f"rotate heading left by g tan(phi)/V per step (phi = {env.evtol.bank_angle_deg:g} deg "
        f"eVTOL, {env.uav.bank_angle_deg:g} deg UAV)",
        "rotate heading right by g tan(phi)/V per step",
        f"flight-path angle {env.evtol.gamma_step_deg:+g} deg (eVTOL) / "
        f"{env.uav.gamma_step_deg:+g} deg (UAV), clipped to +-gamma_max",
        "end normal flight (emergency landing)",
        "end normal flight (controlled landing)",
    ] + [f"V <- V (1 {'+' if r > 0 else '-'} {abs(r):g})" for r in rates]
    return pd.DataFrame({
        "code": list(range(N_ACTIONS)),
        "paper_number": [int(n) for n in PAPER_NUMBER],
        "name": list(names),
        "description (paper)": list(PAPER_ACTIONS),
        "class": [class_names[c] for c in classes],
        "effect (this replication)": effects,
    })


def table_dqn_architecture(cfg: Any = None) -> pd.DataFrame:
    """T2: the policy network layer by layer (each of the UAV and eVTOL DQNs), with the
    paper's sizes beside ours (the paper's output layer says 6: model X1/X5)."""
    from aamrepro.config import Config
    from aamrepro.sim.sensing import obs_dim  # the owner of eq:state_dimension, loaded for T2

    cfg = cfg if cfg is not None else Config()
    d_in = obs_dim(cfg.env.sensing)  # eq:state_dimension
    hidden = list(cfg.dqn.hidden)
    paper_hidden = list(PAPER_NETWORK["hidden"])
    rows = [("Input layer", d_in, PAPER_NETWORK["input"],
             "state vector (model §7), fixed input scaling")]
    for i, h in enumerate(hidden):
        rows.append((f"Hidden layer {i + 1}", h, paper_hidden[i] if i < 2 else None,
                     "fully connected, ReLU"))
    rows.append(("Output layer", cfg.dqn.n_actions, PAPER_NETWORK["output"],
                 "linear, one Q-value per action (paper text says 6: model X1/X5)"))
    df = pd.DataFrame(rows, columns=["layer", "neurons", "neurons (paper)", "notes"])
    df["neurons (paper)"] = df["neurons (paper)"].astype("Int64")
    return df


def _allowed_text(d: Any) -> str:
    """The allowed actions of a DQN config: "all 14" or "0-3, 6-13 (not 4, 5)"."""
    allowed = tuple(d.allowed_actions)
    if allowed == tuple(range(d.n_actions)):
        return f"all {d.n_actions}"
    runs: list[str] = []
    start = prev = allowed[0]
    for a in (*allowed[1:], None):
        if a is not None and a == prev + 1:
            prev = a
            continue
        runs.append(str(start) if start == prev else f"{start}-{prev}")
        if a is not None:
            start = prev = a
    missing = [str(a) for a in range(d.n_actions) if a not in allowed]
    return f"{', '.join(runs)} (not {', '.join(missing)})"


def table_hyperparameters(cfg: Any = None) -> pd.DataFrame:
    """T3: training hyper-parameters of ``cfg`` beside the paper's Table tab:training_
    hyperparameters, plus the values the paper leaves open (marked [A])."""
    from aamrepro.config import Config

    cfg = cfg if cfg is not None else Config()
    d, t, p = cfg.dqn, cfg.train, PAPER_TRAINING
    mant, exp = f"{p['lr']:.0e}".split("e")
    rows: list[tuple[str, Any, str, str]] = [
        ("Training episodes", f"{t.episodes:,}", f"{p['episodes']:,}", "P"),
        ("Time steps per episode", str(cfg.env.horizon), str(p["horizon"]), "P"),
        ("Batch size", str(d.batch_size), str(p["batch_size"]), "P"),
        ("Learning rate", f"{d.lr:g}", f"{mant}e{int(exp)}", "P"),
        ("Discount factor", f"{d.gamma:g}", f"{p['gamma']:g}", "P"),
        ("Replay buffer capacity", f"{d.buffer_capacity:,}", f"{p['buffer_capacity']:,}", "P"),
        ("Target-network update interval", f"every {d.target_sync_episodes} episodes",
         f"every {p['target_sync_episodes']} episodes", "P"),
        ("Hidden layers", " x ".join(str(h) for h in d.hidden),
         " x ".join(str(h) for h in p["hidden"]), "P"),
        ("Optimiser", "Adam", p["optimiser"], "P"),
        ("epsilon_0 / epsilon_min / beta", f"{d.eps_start:g} / {d.eps_min:g} / {d.eps_decay:g}",
         "not given", "A"),
        ("Learning starts (transitions)", f"{d.learning_starts:,}", "not given", "A"),
        ("Gradient steps per env step", f"1 per {d.train_every}", "not given", "A"),
        ("Gradient clipping", "none" if d.grad_clip == 0 else f"{d.grad_clip:g}", "not given",
         "A"),
        ("Seed", str(t.seed), str(p["seed"]), "P"),
        ("Parallel episodes", str(t.parallel_episodes), str(p["parallel_episodes"]),
         "A" if t.parallel_episodes > p["parallel_episodes"] else "P"),
        ("Allowed actions", _allowed_text(d), "all 14 (test: \"among the allowed actions\")",
         "P" if tuple(d.allowed_actions) == tuple(range(d.n_actions)) else "A"),
        ("Convergence check", f"{t.convergence_window}-ep MA, lag {t.convergence_lag}, "
         f"tol {t.convergence_tol:.0%}",
         f"{p['convergence_window']}-ep MA, {p['episodes'] - p['convergence_lag']:,} vs "
         f"{p['episodes']:,}, {p['convergence_tol']:.0%}", "P"),
    ]
    return pd.DataFrame(rows, columns=["parameter", "value", "paper", "source"])


def table_scenario_grid(cfg: Any = None) -> pd.DataFrame:
    """T4: the testing grid, one row per density N and one column per threshold s (m)."""
    from aamrepro.config import Config

    ev = (cfg if cfg is not None else Config()).evaluate
    rows = []
    for n in ev.densities:
        row: dict[str, Any] = {"number of agents": n}
        for s in ev.separations_m:
            row[f"{s:g} m"] = f"({n},{s:g})"
        rows.append(row)
    return pd.DataFrame(rows)


#: The paper's Table tab:testing_reward_stability: (N, s) -> (mean, std, CV %), from
#: :data:`aamrepro.analysis.paper.PAPER_T5` (which also holds the paper's stability verdict).
PAPER_STABILITY: dict[tuple[int, float], tuple[float, float, float]] = {
    k: (mean, std, cv) for k, (mean, std, cv, _stable) in PAPER_T5.items()}


def table_stability(stability: pd.DataFrame, *, cv_threshold: float = 0.10,
                    with_paper: bool = True) -> pd.DataFrame:
    """T5: mean, std, CV (%) and the stability verdict per configuration.

    ``stability``: :func:`aamrepro.analysis.metrics.stability_table` output (``n_agents``,
    ``separation_m``, ``mean``, ``std``, ``cv_abs``, ``stable``), or per-episode rows
    (``episodes.parquet`` with ``reward``), which are passed through it first.
    ``with_paper`` adds the paper's values for the configurations it reports.
    """
    df = stability
    if "mean" not in df.columns:
        df = analysis.stability_table(df, by=("n_agents", "separation_m"),
                                      cv_threshold=cv_threshold)
    out = pd.DataFrame({
        "scenario": [f"{int(n)} agents, sep={s:g}" for n, s in zip(df["n_agents"],
                                                                   df["separation_m"])],
        "n_agents": df["n_agents"].astype(int).to_numpy(),
        "separation_m": df["separation_m"].astype(float).to_numpy(),
        "mean reward": df["mean"].to_numpy(dtype=float),
        "std. dev.": df["std"].to_numpy(dtype=float),
        "CV (%)": 100.0 * df["cv_abs"].to_numpy(dtype=float),
        "stable?": np.where(df["stable"].to_numpy(dtype=bool), "yes", "no"),
    })
    if with_paper:
        keys = list(zip(out["n_agents"], out["separation_m"]))
        nan3 = (np.nan, np.nan, np.nan)
        out["paper mean"] = [PAPER_STABILITY.get(k, nan3)[0] for k in keys]
        out["paper std"] = [PAPER_STABILITY.get(k, nan3)[1] for k in keys]
        out["paper CV (%)"] = [PAPER_STABILITY.get(k, nan3)[2] for k in keys]
    return out.sort_values(["n_agents", "separation_m"]).reset_index(drop=True)


# --------------------------------------------------------------------------------------------
# X0 world audit (issue 10 item 3, model §18)
# --------------------------------------------------------------------------------------------
#: Colours of the LOS sources of :data:`aamrepro.evaluation.audit.SOURCES`, in that order.
SOURCE_COLORS: tuple[str, ...] = ("#4c72b0", "#55a868", "#c44e52", "#8172b2")


def _audit_los_panel(ax: Any, df: pd.DataFrame, x: np.ndarray, names: list[str]) -> None:
    """X0 (a): share of aircraft that start in LOS and of agent-steps in LOS."""
    w = 0.38
    ax.bar(x - w / 2, df["start_los_share"], w, color="#4c72b0", label="aircraft start in LOS")
    ax.bar(x + w / 2, df["los_agent_step_share"], w, color="#dd8452",
           label="agent-steps in LOS")
    ax.set_xticks(x, names)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("share (-)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("(a) LOS at the start and over the episode")


def _audit_events_panel(ax: Any, scenarios: pd.DataFrame | None) -> None:
    """X0 (b): LOS events per episode against N, pooled over s (empty without scenarios)."""
    if scenarios is not None and len(scenarios):
        grp = scenarios.groupby(["world", "policy", "n_agents"], sort=False)[
            ["los_events", "episodes"]].sum().reset_index()
        for (wld, pol), g in grp.groupby(["world", "policy"], sort=False):
            ax.plot(g["n_agents"], g["los_events"] / g["episodes"], marker="o",
                    label=f"{wld}, {pol}")
        ax.legend(fontsize=8)
    ax.set_xlabel("number of aircraft N (-)")
    ax.set_ylabel("LOS events per episode (count)")
    ax.set_title("(b) LOS events, pooled over s")


def _audit_duration_panel(ax: Any, df: pd.DataFrame, x: np.ndarray, names: list[str]) -> None:
    """X0 (c): duration-bin shares of the LOS events, stacked."""
    bins = [c for c in df.columns if c.startswith("event_share_")]
    bin_names = [c.removeprefix("event_share_").replace("gt", ">").replace("_", "-")
                 .replace("s", " s") for c in bins]
    bottom = np.zeros(len(df))
    colors = list(DURATION_COLORS) if len(bins) <= len(DURATION_COLORS) else \
        sns.color_palette("Blues", len(bins))
    for k, (c, lab) in enumerate(zip(bins, bin_names)):
        vals = df[c].fillna(0).to_numpy(dtype=float)
        ax.bar(x, vals, bottom=bottom, color=colors[k], edgecolor="0.3", linewidth=0.4,
               label=lab)
        bottom += vals
    ax.set_xticks(x, names)
    ax.set_ylim(0, 1.25)  # head room: the legend sits above the stacked bars
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.set_ylabel("share of LOS events (-)")
    ax.legend(title="duration", fontsize=7, loc="upper center", ncol=4)
    ax.set_title("(c) LOS-event durations")


def _audit_source_panel(ax: Any, df: pd.DataFrame, x: np.ndarray, names: list[str]) -> None:
    """X0 (d): sources of the LOS pair-steps (:data:`SOURCE_COLORS`), stacked."""
    sources = [c.removeprefix("source_share_") for c in df.columns
               if c.startswith("source_share_")]
    bottom = np.zeros(len(df))
    for k, s in enumerate(sources):
        vals = df[f"source_share_{s}"].fillna(0).to_numpy(dtype=float)
        ax.bar(x, vals, bottom=bottom, color=SOURCE_COLORS[k % len(SOURCE_COLORS)],
               edgecolor="0.3", linewidth=0.4, label=s.replace("_", " "))
        bottom += vals
    ax.set_xticks(x, names)
    ax.set_ylim(0, 1.32)  # head room: the legend sits above the stacked bars
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.set_ylabel("share of LOS pair-steps (-)")
    ax.legend(fontsize=7, framealpha=0.9, loc="upper center", ncol=2)
    ax.set_title("(d) where LOS comes from")


def _audit_lane_panel(ax: Any, df: pd.DataFrame, names: list[str]) -> None:
    """X0 (e): share of aircraft in their own lane at the audit times."""
    lanes = [c for c in df.columns if c.startswith("in_lane_share_t")]
    times = [float(c.removeprefix("in_lane_share_t")) for c in lanes]
    for i in range(len(df)):
        ax.plot(times, df.loc[i, lanes].to_numpy(dtype=float), marker="o",
                label=names[i].replace("\n", ", "))
    ax.set_ylim(-0.02, 1.05)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("share in own lane (-)")
    ax.legend(fontsize=8)
    ax.set_title("(e) aircraft in their own lane")


def _audit_return_panel(ax: Any, df: pd.DataFrame, x: np.ndarray, names: list[str]) -> None:
    """X0 (f): per-aircraft return of flying (the episode, and from step 1 on) against the
    reward of landing at step 0 (model §10-11)."""
    w = 0.27
    for dx, col, color, lab in ((-w, "return_fly", "#4c72b0", "fly: whole episode"),
                                (0.0, "return_continuation", "#8da0cb", "fly: from step 1"),
                                (w, "return_land0", "#c44e52", "land at step 0")):
        bars = ax.bar(x + dx, df[col], w, color=color, label=lab)
        ax.bar_label(bars, fmt="%.0f", fontsize=7, padding=2)
    ax.axhline(0.0, color="0.2", linewidth=0.8)
    ax.set_xticks(x, names)
    ax.set_ylabel("return per aircraft (-)")
    ax.legend(fontsize=8)
    ax.set_title("(f) return of flying vs landing at once")


def world_audit(summary: pd.DataFrame, scenarios: pd.DataFrame | None = None, *,
                title: str | None = None) -> Figure:
    """X0: the world audit (model §18) of :func:`aamrepro.evaluation.audit.audit_world`.

    ``summary``: :func:`aamrepro.evaluation.audit.audit_summary` (one row per ``world`` x
    ``policy``, pooled metrics). ``scenarios``: the audit's per-scenario table, for the panel
    of LOS events per episode against N (pooled over s). Six panels: (a) share of aircraft
    that start in LOS and of agent-steps in LOS; (b) LOS events per episode against N;
    (c) duration-bin shares of the LOS events; (d) sources of the LOS pair-steps; (e) share
    of aircraft in their own lane at the audit times; (f) per-aircraft return of flying (the
    episode, and from step 1 on) against the reward of landing at step 0.
    """
    df = summary.reset_index(drop=True)
    names = [f"{w}\n{p}" for w, p in zip(df["world"], df["policy"])]
    x = np.arange(len(df))
    with _style():
        fig = new_figure((12.0, 7.2))
        axes = fig.subplots(2, 3)
        _audit_los_panel(axes[0, 0], df, x, names)
        _audit_events_panel(axes[0, 1], scenarios)
        _audit_duration_panel(axes[0, 2], df, x, names)
        _audit_source_panel(axes[1, 0], df, x, names)
        _audit_lane_panel(axes[1, 1], df, names)
        _audit_return_panel(axes[1, 2], df, x, names)
        fig.suptitle(title or "World audit without learning (model §18)")
    return fig


def degradation_curve(curve: pd.DataFrame, metrics: Sequence[str] | None = None, *,
                      title: str | None = None) -> Figure:
    """The cost of degraded surveillance (D88): one panel per metric of
    :func:`aamrepro.evaluation.degradation.cost_curve`'s tidy table (``level``,
    ``level_index``, ``policy``, ``metric``, ``mean``, ``lo``, ``hi``), the mean per episode
    against the degradation level with its 95 % interval over episodes, one line per policy."""
    metrics = list(metrics) if metrics is not None else list(dict.fromkeys(curve["metric"]))
    levels = (curve[["level_index", "level"]].drop_duplicates().sort_values("level_index"))
    with _style():
        fig = new_figure((4.0 * len(metrics) + 1.4, 3.4))
        axes = np.atleast_1d(fig.subplots(1, len(metrics)))
        for ax, metric in zip(axes, metrics):
            for pol, d in curve[curve["metric"] == metric].groupby("policy", sort=False):
                d = d.sort_values("level_index")
                ax.plot(d["level_index"], d["mean"], marker="o", label=str(pol))
                ax.fill_between(d["level_index"], d["lo"], d["hi"], alpha=0.2)
            ax.set_xticks(levels["level_index"], levels["level"], rotation=30)
            # a share is already per agent-step; a count is per episode
            ax.set_title(metric.replace("_", " ")
                         + ("" if metric.endswith("_share") else " / episode"))
            ax.set_xlabel("degradation level")
        # outside the panels: with every policy of a study the lines fill the axes
        axes[-1].legend(frameon=False, fontsize="small", loc="upper left",
                        bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        if title:
            fig.suptitle(title)
    return fig
