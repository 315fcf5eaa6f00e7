"""The ``rgb_array`` frame of the PettingZoo env: a top view and a side view of the corridor.

:func:`draw_frame` draws one state of a :class:`~aamrepro.sim.core.SimState` episode (row 0) into
an (H, W, 3) uint8 array with matplotlib's Agg canvas (no window, no pyplot state, so the same
state always gives the same pixels on one matplotlib/FreeType build). matplotlib is imported
here, inside the function, only when a frame is drawn; importing this module (or the env) does
not load it.

Both views are in the corridor's own axis frame (:meth:`Corridor.corridor_coords`): ``l`` along
the axis from the entry (the corridor's bearing plays no part), ``w`` lateral (right of lane
A's travel), altitude ``z`` above ground.

- Top view (left): ``w`` across, ``l`` up; the four lanes of each layer as rectangles (W_c wide;
  the UAV layer in blue, the eVTOL layer in orange: in the top view they overlap).
- Side view (right): ``l`` across, ``z`` up; the two layers as bands (H_c high).
- Aircraft: eVTOLs as triangles, UAVs as circles, coloured by layer; finished aircraft hollow and
  grey at their last position; an arrow of 10 s of their velocity on the live ones.
- LOS pairs (model §9): a red line between two live aircraft closer than either one's D_min; a
  collision pair (closer than D_col) in a thicker dark red.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from aamrepro.sim import safety
from aamrepro.sim.core import ACTIVE, EVTOL, UAV

if TYPE_CHECKING:
    from aamrepro.sim.core import SimState
    from aamrepro.sim.corridor import Corridor

__all__ = ["draw_frame", "FRAME_SIZE_IN", "FRAME_DPI"]

#: Figure size (inches) and resolution of a frame: 1000 x 560 pixels.
FRAME_SIZE_IN: tuple[float, float] = (10.0, 5.6)
FRAME_DPI: int = 100

_LAYER_COLOUR = {UAV: "tab:blue", EVTOL: "tab:orange"}
_DONE_COLOUR = "0.55"
_LOS_COLOUR = "tab:red"
_COL_COLOUR = "darkred"


def draw_frame(corridor: Corridor, state: SimState, d_col_m: float, title: str = "",
               size_in: tuple[float, float] = FRAME_SIZE_IN, dpi: int = FRAME_DPI,
               volume: str = "sphere", band_m: float = 150.0) -> np.ndarray:
    """One frame, (H, W, 3) uint8, of episode 0 of ``state`` (see the module docstring).

    ``d_col_m`` is the collision distance D_col (model §9) used to mark collision pairs;
    ``title`` is printed above the two views.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    fig = Figure(figsize=size_in, dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    top, side = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.6]})

    length = float(corridor.axis_length)
    w_half, h_half = corridor.lane_width / 2, corridor.lane_height / 2
    span = corridor.half_span
    status = state.status[0]
    present = state.present[0]
    live = (status == ACTIVE) & present
    kind = state.kind[0].astype(np.intp)
    pos = state.pos[0]
    c = corridor.corridor_coords(pos, kind)  # (N, 3): l, w, h - layer z
    l_ax, w_ax, z = c[:, 0], c[:, 1], pos[:, 2]
    # velocity in the axis frame (horizontal part along axis_d / axis_s)
    vel = state.vel[0]
    v_l = vel[:, 0] * corridor.axis_d[0] + vel[:, 1] * corridor.axis_d[1]
    v_w = vel[:, 0] * corridor.axis_s[0] + vel[:, 1] * corridor.axis_s[1]

    # ---- lanes
    for t in (UAV, EVTOL):
        for off in corridor.lane_offsets:
            top.add_patch(Rectangle((off - w_half, 0.0), 2 * w_half, length,
                                    facecolor=_LAYER_COLOUR[t], alpha=0.12,
                                    edgecolor=_LAYER_COLOUR[t], linewidth=0.6))
        zc = float(corridor.layer_z[t])
        side.add_patch(Rectangle((0.0, zc - h_half), length, 2 * h_half,
                                 facecolor=_LAYER_COLOUR[t], alpha=0.15,
                                 edgecolor=_LAYER_COLOUR[t], linewidth=0.6))

    # ---- LOS and collision pairs among live aircraft
    if state.dist is not None:
        dist = state.dist[0]
    else:
        dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    # the LOS volume of env.safety (D86): volume, band_m
    _, los_pair, col_pair = safety.los_pairs(pos, dist, state.dmin[0], live, d_col_m, volume,
                                             band_m)
    ii, jj = np.nonzero(np.triu(los_pair, 1))
    for i, j in zip(ii.tolist(), jj.tolist()):
        colour, lw = (_COL_COLOUR, 2.2) if col_pair[i, j] else (_LOS_COLOUR, 1.0)
        top.plot([w_ax[i], w_ax[j]], [l_ax[i], l_ax[j]], color=colour, linewidth=lw, zorder=2)
        side.plot([l_ax[i], l_ax[j]], [z[i], z[j]], color=colour, linewidth=lw, zorder=2)

    # ---- aircraft
    for t, marker in ((UAV, "o"), (EVTOL, "^")):
        on = live & (kind == t)
        off = present & ~live & (kind == t)
        for ax, x, y in ((top, w_ax, l_ax), (side, l_ax, z)):
            ax.scatter(x[on], y[on], s=26, marker=marker, color=_LAYER_COLOUR[t], zorder=3,
                       edgecolors="black", linewidths=0.4)
            ax.scatter(x[off], y[off], s=26, marker=marker, facecolors="none",
                       edgecolors=_DONE_COLOUR, linewidths=0.8, zorder=3)
        if np.any(on):
            top.quiver(w_ax[on], l_ax[on], 10 * v_w[on], 10 * v_l[on], angles="xy",
                       scale_units="xy", scale=1.0, width=0.004, color=_LAYER_COLOUR[t],
                       zorder=3)

    margin = 0.05 * length
    top.set_xlim(-span - 0.4 * span, span + 0.4 * span)
    top.set_ylim(-margin, length + margin)
    top.set_xlabel("lateral w (m)")
    top.set_ylabel("along corridor l (m)")
    top.set_title("top view", fontsize=10)
    side.set_xlim(-margin, length + margin)
    z_lo = float(corridor.layer_z.min()) - 4 * h_half
    z_hi = float(corridor.layer_z.max()) + 4 * h_half
    side.set_ylim(max(0.0, z_lo - 100.0), z_hi + 100.0)
    side.set_xlabel("along corridor l (m)")
    side.set_ylabel("altitude z (m)")
    side.set_title("side view", fontsize=10)
    legend = [
        Line2D([], [], marker="o", linestyle="", color=_LAYER_COLOUR[UAV], label="UAV"),
        Line2D([], [], marker="^", linestyle="", color=_LAYER_COLOUR[EVTOL], label="eVTOL"),
        Line2D([], [], marker="o", linestyle="", markerfacecolor="none",
               markeredgecolor=_DONE_COLOUR, label="finished"),
        Line2D([], [], color=_LOS_COLOUR, label="LOS pair"),
        Line2D([], [], color=_COL_COLOUR, linewidth=2.2, label="collision pair"),
    ]
    side.legend(handles=legend, loc="upper center", ncol=5, fontsize=7, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    canvas.draw()
    frame = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    return frame
