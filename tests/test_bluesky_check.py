"""This package's state-based detection and MVP against BlueSky's own (issue 29, item 4).

Identical encounter states are built in both simulators: positions in a local azimuthal-
equidistant frame (pyproj, :func:`aamrepro.sim.corridor.local_projection`) converted to
BlueSky's latitude/longitude, altitude, track, ground speed (= TAS, no wind) and vertical speed.
BlueSky (``bluesky-simulator``, the ``bluesky`` extra, installed by ``make venv``) runs headless
in one subprocess per test session (``tests/bluesky_driver.py``: its global state stays out of
this process; its start takes a few seconds); its detector and MVP resolver run once.

Compared on 200 seeded random encounters plus four hand cases (head-on, crossing, overtaking,
climbing through a layer): the conflict pairs (exactly), tcpa, dcpa, t_in, the current distance,
t_out (BlueSky does not return it: read from a time-reversed twin of each encounter, whose t_in
is T - t_out), each pair's MVP vector and the resolved track. Tolerances: BlueSky measures
distance and bearing on a flat earth (``kwikqdrdist``), pyproj on the ellipsoid, which at these
ranges (< 3 km) differ by up to ~0.3 %: distances to 0.5 % + 0.5 m, tcpa to 0.5 % + 0.05 s,
dcpa to 0.5 % of the range + 0.5 m, t_in and t_out to 1 s (near a grazing miss, dcpa ~ R,
they move fast with the range), the median relative MVP difference below 1 % (single pairs
with t_in ~ 0 or dcpa ~ R are ill-conditioned), resolved tracks to 5 deg. The algorithm itself
is compared on BlueSky's own geometry (each pair rebuilt from its bearing and distance), where
everything agrees to 1e-6.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aamrepro.evaluation.detection import detect
from aamrepro.evaluation.mvp import mvp_pair, mvp_velocity_change
from aamrepro.sim.corridor import local_projection

RPZ, HPZ, LOOK, MARGIN, T_TWIN = 350.0, 100.0, 60.0, 1.05, 60.0
N_RANDOM = 200


def _hand_cases() -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """(p_own, v_own, p_int, v_int): head-on (with a 40 m offset), crossing at 90 deg,
    overtaking, a climb through the other's level."""
    z = 300.0
    return [
        (np.array([0, 0, z]), np.array([0, 20.0, 0]), np.array([40, 1500, z]),
         np.array([0, -20.0, 0])),
        (np.array([0, 0, z]), np.array([0, 25.0, 0]), np.array([-1000, 1000, z]),
         np.array([25.0, 0, 0])),
        (np.array([0, 0, z]), np.array([0, 26.0, 0]), np.array([50, 400, z]),
         np.array([0, 7.0, 0])),
        (np.array([0, 0, z]), np.array([0, 20.0, 0]), np.array([100, 900, z - 150]),
         np.array([0, -5.0, 5.0])),
    ]


def _random_cases(n: int, seed: int = 29) -> list[tuple[np.ndarray, ...]]:
    """Encounters built around a drawn CPA (tcpa in 5..50 s, miss up to 1.5 R), half of them
    with vertical speeds and an altitude offset."""
    rng = np.random.default_rng(seed)
    out = []
    for e in range(n):
        v_own = _vel(rng.uniform(7, 30), rng.uniform(0, 360), 0.0)
        v_int = _vel(rng.uniform(7, 30), rng.uniform(0, 360), 0.0)
        dz = 0.0
        if e % 2:
            v_own[2], v_int[2] = rng.uniform(-3, 3, size=2)
            dz = rng.uniform(-150, 150)
        vr = v_int - v_own
        t = rng.uniform(5, 50)
        perp = np.array([-vr[1], vr[0], 0.0]) / max(np.hypot(vr[0], vr[1]), 1e-9)
        miss = perp * rng.uniform(0, 1.5 * RPZ) * rng.choice([-1, 1])
        rel = miss - vr * t
        rel[2] = dz
        p_own = np.array([0, 0, 300.0])
        out.append((p_own, v_own, p_own + rel, v_int))
    return out


def _vel(gs: float, trk_deg: float, vs: float) -> np.ndarray:
    t = np.radians(trk_deg)
    return np.array([gs * np.sin(t), gs * np.cos(t), vs])


def _aircraft(cases: list[tuple[np.ndarray, ...]], twin: bool) -> list[dict]:
    """BlueSky aircraft of every case, each case on its own spot 0.3 deg apart (no pair of
    different cases comes near another); ``twin``: propagated T_TWIN s, velocities reversed."""
    acs = []
    for e, (po, vo, pi, vi) in enumerate(cases):
        lat0, lon0 = 40.0 + 0.3 * (e // 25) + (15.0 if twin else 0.0), 2.0 + 0.45 * (e % 25)
        inv = local_projection(lat0, lon0)
        for name, p, v in (("O", po, vo), ("I", pi, vi)):
            if twin:
                p, v = p + v * T_TWIN, -v
            lon, lat = inv.transform(p[0], p[1], direction="INVERSE")
            acs.append({"id": f"{'T' if twin else 'E'}{e}{name}", "lat": lat, "lon": lon,
                        "alt": float(p[2]), "gs": float(np.hypot(v[0], v[1])),
                        "trk": float(np.degrees(np.arctan2(v[0], v[1])) % 360.0),
                        "vs": float(v[2])})
    return acs


@pytest.fixture(scope="module")
def bluesky_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[list, dict]:
    """BlueSky's answers for the hand and random cases (one subprocess)."""
    pytest.importorskip("bluesky", reason="the bluesky extra (make venv installs it)")
    cases = _hand_cases() + _random_cases(N_RANDOM)
    d = tmp_path_factory.mktemp("bluesky")
    spec = {"rpz": RPZ, "hpz": HPZ, "dtlookahead": LOOK, "margin": MARGIN,
            "aircraft": _aircraft(cases, False) + _aircraft(cases, True)}
    (d / "in.json").write_text(json.dumps(spec))
    driver = Path(__file__).with_name("bluesky_driver.py")
    subprocess.run([sys.executable, str(driver), str(d / "in.json"), str(d / "out.json")],
                   check=True, cwd=d, capture_output=True, timeout=300)
    return cases, json.loads((d / "out.json").read_text())


def _ours(cases: list) -> dict[str, np.ndarray]:
    """This package's detection and MVP on the same cases, both orientations: (2E, 1) pairs."""
    rp, rv = [], []
    for po, vo, pi, vi in cases:
        rp += [pi - po, po - pi]
        rv += [vi - vo, vo - vi]
    rp, rv = np.array(rp)[:, None, :], np.array(rv)[:, None, :]
    valid = np.ones(rp.shape[:2], dtype=bool)
    c = detect(rp, rv, valid, RPZ, LOOK, zone="cylinder", half_height_m=HPZ)
    dvp = mvp_pair(rp, rv, c, RPZ, HPZ, LOOK, margin_h=MARGIN, margin_v=MARGIN, t_min_s=1e-9)
    return {"c": c, "dv": dvp[:, 0], "dv_own": mvp_velocity_change(dvp, c.conflict)}


def _key(e: int, own_first: bool, prefix: str = "E") -> tuple[str, str]:
    o, i = f"{prefix}{e}O", f"{prefix}{e}I"
    return (o, i) if own_first else (i, o)


def test_bluesky_versions(bluesky_run: tuple) -> None:
    """The pinned BlueSky, its state-based detector and MVP were the ones that ran."""
    from importlib.metadata import version

    assert version("bluesky-simulator") == "1.1.1"
    _, out = bluesky_run
    assert out["detector"] in ("StateBased", "CStateBased") and out["resolver"] == "MVP"


def test_bluesky_compiled_geo_finding(bluesky_run: tuple) -> None:
    """The finding of D96: with the compiled geo that BlueSky 1.1.1 selects at ``bs.init``
    (``bluesky.tools.geo._cgeo``), ``kwikqdrdist_matrix`` returned bearings that are not
    antisymmetric (seen: qdr[1, 0] = qdr[0, 1] = 1.5 deg where 181.5 deg is right), and the
    detector then reports fewer conflict pairs on the same states than with BlueSky's own
    pure-Python geo (``_geo``), which the comparison uses. If a later BlueSky fixes it, this
    test says so."""
    _, out = bluesky_run
    assert out["n_pairs_compiled_geo"] < len(out["pairs"])


def test_detection_and_mvp_match_bluesky(bluesky_run: tuple) -> None:
    cases, out = bluesky_run
    ours = _ours(cases)
    c = ours["c"]
    theirs = {(p["own"], p["int"]): p for p in out["pairs"]}
    twins = {k: p for k, p in theirs.items() if k[0].startswith("T")}
    mine = {_key(r // 2, r % 2 == 0) for r in np.flatnonzero(c.conflict[:, 0])}
    assert mine == {k for k in theirs if k[0].startswith("E")}
    assert len(mine) >= 100  # the cases exercise conflicts, not only misses
    diff: dict[str, list[float]] = {q: [] for q in ("tcpa", "dcpa", "t_in", "dist", "t_out",
                                                    "dv")}
    ok: dict[str, bool] = {}
    rel_dv: list[float] = []
    for r in np.flatnonzero(c.conflict[:, 0]):
        e, first = r // 2, r % 2 == 0
        p = theirs[_key(e, first)]
        for q, mine_q, tol in (("tcpa", c.tcpa, 0.05), ("dcpa", c.dcpa, 0.5 + 5e-3 * c.dist[r, 0]),
                               ("t_in", c.t_in, 1.0), ("dist", c.dist, 0.5)):
            ok[q] = ok.get(q, True) and abs(mine_q[r, 0] - p[q]) <= tol + 5e-3 * abs(p[q])
            diff[q].append(abs(mine_q[r, 0] - p[q]))
        dv = np.array(p["dv"])
        rel_dv.append(float(np.abs(ours["dv"][r] - dv).max() / max(np.abs(dv).max(), 1e-9)))
        diff["dv"].append(float(np.abs(ours["dv"][r] - dv).max()))
        tw = twins.get(_key(e, first, "T"))
        if tw is not None and 0 < c.t_out[r, 0] < T_TWIN:
            t_out = T_TWIN - tw["t_in"]
            ok["t_out"] = ok.get("t_out", True) and abs(c.t_out[r, 0] - t_out) <= 1.0
            diff["t_out"].append(abs(c.t_out[r, 0] - t_out))
    print("max abs differences over", len(mine), "conflict pairs:",
          {q: (len(v), float(np.max(v))) for q, v in diff.items()},
          "max relative MVP difference:", max(rel_dv))
    assert len(diff["t_out"]) >= 50
    assert all(ok.values()), ok
    # MVP vectors: exact on BlueSky's geometry (the next test); here the typical pair
    assert np.median(rel_dv) <= 0.01


def test_algorithm_matches_bluesky_on_its_geometry(bluesky_run: tuple) -> None:
    """The algorithm alone: each BlueSky pair's relative state rebuilt from BlueSky's own
    bearing and distance (its flat-earth geometry) and altitudes and velocities; then tcpa,
    dcpa, t_in and the MVP vector agree to rounding (1e-6 relative + 1e-6 absolute)."""
    cases, out = bluesky_run
    worst = {q: 0.0 for q in ("tcpa", "dcpa", "t_in", "dv")}
    for p in out["pairs"]:
        if not p["own"].startswith("E"):
            continue
        e, own_first = int(p["own"][1:-1]), p["own"].endswith("O")
        po, vo, pi, vi = cases[e]
        if not own_first:
            po, vo, pi, vi = pi, vi, po, vo
        q = np.radians(p["qdr"])
        rp = np.array([[[p["dist"] * np.sin(q), p["dist"] * np.cos(q), pi[2] - po[2]]]])
        rv = (vi - vo)[None, None, :]
        c = detect(rp, rv, np.ones((1, 1), bool), RPZ, LOOK, zone="cylinder", half_height_m=HPZ)
        dv = mvp_pair(rp, rv, c, RPZ, HPZ, LOOK, margin_h=MARGIN, margin_v=MARGIN, t_min_s=1e-9)
        assert c.conflict[0, 0]
        for name, mine, theirs in (("tcpa", c.tcpa[0, 0], p["tcpa"]),
                                   ("dcpa", c.dcpa[0, 0], p["dcpa"]),
                                   ("t_in", c.t_in[0, 0], p["t_in"])):
            assert mine == pytest.approx(theirs, rel=1e-6, abs=1e-6), (name, e)
            worst[name] = max(worst[name], abs(mine - theirs))
        np.testing.assert_allclose(dv[0, 0], p["dv"], rtol=1e-6, atol=1e-6)
        worst["dv"] = max(worst["dv"], float(np.abs(dv[0, 0] - p["dv"]).max()))
    print("on BlueSky's geometry, max abs differences:", worst)


def test_resolved_track_and_los_match_bluesky(bluesky_run: tuple) -> None:
    """The summed resolution (BlueSky's ``resolve``, horizontal: SPD + HDG) gives the same
    track, and the LOS pairs agree."""
    cases, out = bluesky_run
    ours = _ours(cases)
    worst = 0.0
    for r in np.flatnonzero(ours["c"].conflict[:, 0]):
        e, first = r // 2, r % 2 == 0
        po, vo, pi, vi = cases[e]
        v = (vo if first else vi) + ours["dv_own"][r]
        trk = np.degrees(np.arctan2(v[0], v[1])) % 360.0
        d = abs((trk - out["trk"][_key(e, first)[0]] + 180.0) % 360.0 - 180.0)
        worst = max(worst, d)
    los = {tuple(p) for p in out["los"] if p[0].startswith("E")}
    mine = {_key(r // 2, r % 2 == 0) for r in np.flatnonzero(ours["c"].los[:, 0])}
    print("max abs track difference (deg):", worst, "; LOS pairs:", len(los))
    assert mine == los
    assert worst <= 5.0
