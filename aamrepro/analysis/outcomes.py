"""How a policy resolves: per-aircraft outcomes and conflicts by origin (D89).

Two families over the evaluation tables (:data:`aamrepro.evaluation.tables.SCHEMAS`):

- :func:`outcome_shares`: every present aircraft ends in exactly one outcome of
  :data:`OUTCOMES` (its final status, model §9 terminations: valid exit, invalid exit out of
  the corridor, emergency landing, controlled landing, collided, energy depleted, still flying
  at the horizon), so the shares of a grid sum to 1. Landings are counted per *aircraft*
  here, not per action (a landing ends a flight in one action; its share of all actions is
  tiny even where a tenth of the aircraft land).
- :func:`conflict_table`: the LOS events of the ``events`` table by origin (present at t = 0:
  the pair was placed in LOS by the traffic model, the same under every policy; arisen in
  flight: every other event) and by pair type (UAV-UAV, UAV-eVTOL, eVTOL-eVTOL), per threshold
  column s: events per episode and per flight hour, the distribution of the LOS spell
  durations (quantiles, not only the mean) and of the intrusion severity
  1 - d_min / D_min (:func:`aamrepro.analysis.metrics.los_severity`).

Tables evaluated before these columns existed (D89) load as before: their missing outcomes
are NaN (never 0), and :func:`outcome_shares` says which columns it lacked.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from aamrepro.analysis.metrics import RUN_KEYS, flight_hours, keys_present, los_severity
from aamrepro.sim.rollout import OUTCOME_COLUMNS

__all__ = [
    "OUTCOMES",
    "OUTCOME_LABELS",
    "PAIR_TYPES",
    "ORIGINS",
    "DURATION_QUANTILES",
    "outcome_shares",
    "pair_type",
    "conflict_table",
]

#: The outcome columns of the ``scenarios`` table, in report order (D89).
OUTCOMES: tuple[str, ...] = OUTCOME_COLUMNS
#: Their labels in the report.
OUTCOME_LABELS: dict[str, str] = {
    "valid_exits": "valid exit", "invalid_exits": "invalid exit (out of corridor)",
    "landed_emergency": "emergency landing", "landed_controlled": "controlled landing",
    "collided": "collided", "energy_depleted": "energy depleted",
    "flying_at_horizon": "still flying at the horizon"}
#: Pair types of an LOS event, by the two aircraft's types (D89).
PAIR_TYPES: tuple[str, ...] = ("uav-uav", "uav-evtol", "evtol-evtol")
#: Origins of an LOS event: present at t = 0 or arisen in flight (issue 19 item 6).
ORIGINS: tuple[str, ...] = ("at_start", "in_flight")
#: Quantiles of the LOS spell durations and severities that :func:`conflict_table` reports.
DURATION_QUANTILES: tuple[float, ...] = (0.5, 0.9)


def _aircraft(rows: pd.DataFrame) -> np.ndarray:
    """Present aircraft of each scenario row: the sum of its (exclusive) outcomes where the
    table has them all, else the testing split of N (N // 2 eVTOLs, the rest UAVs) x episodes,
    as the grid places them."""
    if all(c in rows.columns for c in OUTCOMES):
        return rows[list(OUTCOMES)].to_numpy(float).sum(axis=1)
    n = rows["n_agents"].to_numpy(np.int64)
    per = n.astype(float)
    if "type" in rows.columns:
        t = rows["type"].to_numpy()
        per = np.where(t == "evtol", n // 2, np.where(t == "uav", n - n // 2, n)).astype(float)
    return per * rows["episodes"].to_numpy(float)


def outcome_shares(scenarios: pd.DataFrame, by: Sequence[str] | None = RUN_KEYS,
                   type_: str = "all") -> pd.DataFrame:
    """Per group of ``by``: ``aircraft``, and per outcome of :data:`OUTCOMES` its count and its
    share of the aircraft (``<outcome>_share``), plus ``landed`` / ``landed_share`` (both
    landings); the shares sum to 1. ``type_`` picks the scenario rows (``all``, ``uav``,
    ``evtol``). An outcome column the tables lack (evaluated before it existed) is NaN, never
    0; ``missing`` names those columns (empty string when none)."""
    sc = scenarios[scenarios["type"] == type_] if "type" in scenarios.columns else scenarios
    keys = keys_present(sc, by)
    tmp = sc[keys].copy()
    tmp["aircraft"] = _aircraft(sc)
    missing = [c for c in OUTCOMES if c not in sc.columns]
    for c in OUTCOMES:
        tmp[c] = sc[c].to_numpy(float) if c in sc.columns else np.nan
    cols = ["aircraft", *OUTCOMES]
    if keys:
        out = tmp.groupby(keys, sort=False)[cols].sum(min_count=1).reset_index()
    else:
        out = pd.DataFrame([tmp[cols].sum(min_count=1)])
    out["landed"] = out["landed_emergency"] + out["landed_controlled"]
    denom = out["aircraft"].where(out["aircraft"] > 0)
    for c in (*OUTCOMES, "landed"):
        out[f"{c}_share"] = out[c] / denom
    out["missing"] = ", ".join(missing)
    return out


def pair_type(type_i: pd.Series | np.ndarray, type_j: pd.Series | np.ndarray) -> np.ndarray:
    """The pair type of each event (:data:`PAIR_TYPES`) from its two aircraft's types
    (``uav`` / ``evtol``), whichever order they are in."""
    a, b = np.asarray(type_i, dtype=str), np.asarray(type_j, dtype=str)
    n_ev = (a == "evtol").astype(int) + (b == "evtol").astype(int)
    return np.asarray(PAIR_TYPES)[n_ev]


def _spell_stats(ev: pd.DataFrame) -> dict[str, float]:
    """Duration and severity of a set of LOS events: mean, the quantiles of
    :data:`DURATION_QUANTILES` and the maximum (NaN for none)."""
    out: dict[str, float] = {}
    for name, vals in (("duration_s", ev["duration_s"].to_numpy(float)),
                       ("severity", los_severity(ev).to_numpy(float))):
        empty = vals.size == 0
        out[f"{name}_mean"] = float(vals.mean()) if not empty else np.nan
        for q in DURATION_QUANTILES:
            out[f"{name}_q{round(100 * q)}"] = float(np.quantile(vals, q)) if not empty \
                else np.nan
        out[f"{name}_max"] = float(vals.max()) if not empty else np.nan
    out["open_at_end_share"] = (float(ev["open_at_end"].mean()) if len(ev)
                                and "open_at_end" in ev.columns else np.nan)
    return out


def conflict_table(scenarios: pd.DataFrame, events: pd.DataFrame, dt: float,
                   by: Sequence[str] = (*RUN_KEYS, "separation_m")) -> pd.DataFrame:
    """LOS events by origin and pair type per group of ``by`` (default: per grid and threshold
    column s; D89).

    One row per group x ``origin`` (``at_start``, ``in_flight``, ``all``) x ``pair_type``
    (:data:`PAIR_TYPES` and ``all``): ``events``, ``per_episode`` (over the group's episodes),
    ``per_fh`` (per flight hour of the group: active agent-steps x dt / 3600, the same
    denominator for every split so that the splits add up), the spell durations (``duration_s_``
    mean, q50, q90, max; an event still open at the end of the horizon is cut there, see
    ``open_at_end_share``) and the severity 1 - d_min / D_min (``severity_`` mean, q50, q90,
    max). Groups without any event keep their rows (0 events, NaN durations).
    """
    sc = scenarios[scenarios["type"] == "all"] if "type" in scenarios.columns else scenarios
    keys = keys_present(sc, by)
    base = sc[keys].copy()
    base["episodes"] = sc["episodes"].to_numpy(float)
    base["flight_hours"] = flight_hours(sc, dt)
    groups = base.groupby(keys, sort=True)[["episodes", "flight_hours"]].sum().reset_index()
    los = events[events["kind"] == "los"] if "kind" in events.columns else events
    los = los.assign(_origin=np.where(los["at_start"].to_numpy(bool), "at_start", "in_flight"),
                     _pair=pair_type(los["type_i"], los["type_j"]))
    grouped = ({(k if isinstance(k, tuple) else (k,)): v for k, v in los.groupby(keys, sort=False)}
               if keys and len(los) else {})
    rows = []
    for g in groups.itertuples(index=False):
        gkey = tuple(getattr(g, k) for k in keys)
        sub = grouped.get(gkey, los.iloc[:0]) if keys else los
        for origin in (*ORIGINS, "all"):
            o = sub if origin == "all" else sub[sub["_origin"] == origin]
            for pt in (*PAIR_TYPES, "all"):
                e = o if pt == "all" else o[o["_pair"] == pt]
                n_ev = float(len(e))
                rows.append({**dict(zip(keys, gkey)), "origin": origin, "pair_type": pt,
                             "events": int(n_ev), "episodes": g.episodes,
                             "flight_hours": g.flight_hours,
                             "per_episode": n_ev / g.episodes if g.episodes else np.nan,
                             "per_fh": n_ev / g.flight_hours if g.flight_hours else np.nan,
                             **_spell_stats(e)})
    return pd.DataFrame(rows)
