"""Run BlueSky's own state-based detection and MVP on given encounters (issue 29).

Called as a subprocess by ``tests/test_bluesky_check.py`` (BlueSky's global state stays out of
the test process): ``python tests/bluesky_driver.py IN.json OUT.json``. IN: ``rpz``, ``hpz``
(m), ``dtlookahead`` (s), ``margin`` and ``aircraft``, a list of dicts (id, lat, lon, alt m,
trk deg, gs m/s, vs m/s). BlueSky is initialised headless once; the aircraft are created, their
states set exactly (no wind: TAS = GS), then the detector's and the resolver's own update
functions run once (one detection/resolution step, no integration). OUT: per conflict pair
(ownship id, intruder id) BlueSky's tcpa, dcpa, tLOS, dist, its per-pair MVP vector and the
LOS pairs, plus each aircraft's resolved track from the resolver's ``resolve``.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def main(src: str, dst: str) -> None:
    import bluesky as bs

    spec = json.loads(open(src).read())
    bs.init(mode="sim", detached=True)
    bs.stack.stack("ASAS ON")
    bs.stack.stack("RESO MVP")
    bs.stack.process()
    # Finding (issue 29, D96): the compiled geo of 1.1.1 (bluesky.tools.geo._cgeo) returns a
    # symmetric bearing matrix from kwikqdrdist_matrix (qdr[j, i] = qdr[i, j], not + 180 deg), so
    # the detector sees every pair's second aircraft looking the wrong way and reports most
    # conflicts from one side only. BlueSky's own pure-Python geo (_geo) is right: use it.
    from bluesky.tools import geo
    from bluesky.tools.geo import _geo

    compiled = geo.kwikqdrdist_matrix
    traf = bs.traf
    acs = spec["aircraft"]
    col = {k: np.array([a[k] for a in acs], dtype=float) for k in ("lat", "lon", "trk", "alt")}
    traf.cre([a["id"] for a in acs], "B738", col["lat"], col["lon"], col["trk"], col["alt"],
             np.full(len(acs), 100.0))
    n = traf.ntraf
    gs = np.array([a["gs"] for a in acs], dtype=float)
    trk = np.array([a["trk"] for a in acs], dtype=float)
    traf.lat[:] = [a["lat"] for a in acs]
    traf.lon[:] = [a["lon"] for a in acs]
    traf.alt[:] = [a["alt"] for a in acs]
    traf.vs[:] = [a["vs"] for a in acs]
    for arr in (traf.tas, traf.gs):
        arr[:] = gs
    traf.trk[:] = trk
    traf.hdg[:] = trk
    traf.gseast[:] = gs * np.sin(np.radians(trk))
    traf.gsnorth[:] = gs * np.cos(np.radians(trk))
    cd, cr = traf.cd, traf.cr
    cd.rpz[:] = spec["rpz"]
    cd.hpz[:] = spec["hpz"]
    cd.dtlookahead[:] = spec["dtlookahead"]
    cr.resofach = cr.resofacv = spec["margin"]
    cd.update(traf, traf)  # as shipped (compiled geo): the finding's count
    n_compiled = len(cd.confpairs)
    geo.kwikqdrdist_matrix = _geo.kwikqdrdist_matrix
    cd.update(traf, traf)
    geo.kwikqdrdist_matrix = compiled
    pairs = []
    for (a1, a2), qdr, dist, dcpa, tcpa, tlos in zip(cd.confpairs, cd.qdr, cd.dist, cd.dcpa,
                                                      cd.tcpa, cd.tLOS):
        i1, i2 = traf.id.index(a1), traf.id.index(a2)
        dv, tsolv = cr.MVP(traf, traf, cd, qdr, dist, tcpa, tlos, i1, i2)
        pairs.append({"own": a1, "int": a2, "tcpa": float(tcpa), "dcpa": float(dcpa),
                      "t_in": float(tlos), "dist": float(dist),
                      "qdr": float(qdr), "dv": [float(x) for x in dv]})
    newtrk, _, _, _ = cr.resolve(cd, traf, traf)
    from bluesky.traffic.asas import ConflictDetection, ConflictResolution

    out = {"detector": ConflictDetection.selected().__name__,
           "resolver": ConflictResolution.selected().__name__, "n": n,
           "n_pairs_compiled_geo": n_compiled,
           "pairs": pairs, "los": [list(p) for p in cd.lospairs],
           "trk": dict(zip(traf.id, (float(t) for t in np.asarray(newtrk))))}
    open(dst, "w").write(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
