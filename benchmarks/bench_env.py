"""Benchmark: agent-steps per second of the vectorised simulator (observe + step).

Issue 2, Performance: the vectorised ``Simulator.observe`` + ``Simulator.step`` at
B = 50 episodes x N = 24 aircraft and at B = 1 x N = 36, under maintain-only and uniform-random
actions, beside a straightforward per-agent Python loop of the same step (kept here only, in
:class:`LoopSim`), and the ratio. Targets on the 2-core reference machine: >= 1,000,000
agent-steps/s at 50 x 24 and >= 100,000 at 1 x 36.

    python benchmarks/bench_env.py [--repeats 5] [--steps 50] [--loop-repeats 5] [--no-check]

Conventions:

- one agent-step = one slot of one episode advanced by one observe + step (B N slot-steps per
  step; the vectorised step costs the same for a finished slot as for a flying one). The
  "active" column gives the mean fraction of slots still flying, the same for both
  implementations because both run the same kind of episodes;
- timings are wall clock, the best of ``--repeats`` runs of ``--steps`` steps from a fresh
  reset (paper surveillance and process noise on); the rate from this process's CPU time is
  shown beside it in parentheses (less sensitive to other processes on a shared machine); the
  loop runs one episode at a time (its per-agent cost does not depend on B), so its rate is
  N x steps / time;
- the agreement check runs both implementations from the same states, step after step, with
  the noise off (``ideal`` surveillance, zero process-noise sigmas), and prints the largest
  differences.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro.config import IDEAL_SURVEILLANCE, EnvConfig, ProcessNoiseConfig
from aamrepro.sim import dynamics, power, reward
from aamrepro.sim.actions import (
    CONTROLLED_LANDING,
    EMERGENCY_LANDING,
    TURN_LEFT,
    TURN_RIGHT,
    VERTICAL,
)
from aamrepro.sim.core import (
    ACTIVE,
    COLLIDED,
    CONTROLLED_LANDED,
    EMERGENCY_LANDED,
    ENERGY_DEPLETED,
    INVALID_EXIT,
    VALID_EXIT,
    SimState,
    Simulator,
)


# ----------------------------------------------------------------------------------------------
# The per-agent loop (one episode, plain Python floats, the library's equation functions)
# ----------------------------------------------------------------------------------------------
@dataclass
class Episode:
    """One episode as Python lists: pos[i], vel[i] are [x, y, z] lists of floats."""

    pos: list[list[float]]
    vel: list[list[float]]
    energy: list[float]
    kind: list[int]
    lane: list[int]
    status: list[int]
    dmin: list[float]

    @classmethod
    def of(cls, state: SimState, b: int) -> Episode:
        return cls(pos=state.pos[b].tolist(), vel=state.vel[b].tolist(),
                   energy=state.energy[b].tolist(), kind=state.kind[b].tolist(),
                   lane=state.lane[b].tolist(), status=state.status[b].tolist(),
                   dmin=state.dmin[b].tolist())


class LoopSim:
    """SPEC §4-11 for one episode, one agent at a time (the reference for the vectorised core)."""

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self.cfg = sim.cfg
        self.cor = sim.corridor
        self.kp = sim.kp
        self.afs = (self.cfg.uav, self.cfg.evtol)

    # -------------------------------------------------------------------------- observe
    def observe(self, ep: Episode, rng: np.random.Generator):
        """(obs (N, d_s) float32, risk [N], neighbours [N][K]) of every slot."""
        sv, sens = self.cfg.surveillance, self.cfg.sensing
        n, k = len(ep.kind), sens.k_neighbors
        width = self.sim.obs_dim
        obs = np.zeros((n, width), dtype=np.float32)
        risk = [0.0] * n
        nbrs = [[-1] * k for _ in range(n)]
        sig_psi, sig_gam = math.radians(sv.sigma_heading_deg), math.radians(sv.sigma_gamma_deg)
        # each aircraft's broadcast state: noisy position, velocity (V, psi, gamma) and energy
        p_hat, v_hat = [None] * n, [None] * n
        for i in range(n):
            if ep.status[i] != ACTIVE:
                continue
            z = rng.standard_normal(7)
            x, y, h = ep.pos[i]
            vx, vy, vz = ep.vel[i]
            p_hat[i] = [x + sv.sigma_pos_self_m * z[0], y + sv.sigma_pos_self_m * z[1],
                        h + sv.sigma_pos_self_m * z[2]]
            speed = math.sqrt(vx * vx + vy * vy + vz * vz) + sv.sigma_speed_mps * z[3]
            psi = math.atan2(vy, vx) + sig_psi * z[4]
            gam = math.atan2(vz, math.hypot(vx, vy)) + sig_gam * z[5]
            v_hat[i] = [speed * math.cos(gam) * math.cos(psi),
                        speed * math.cos(gam) * math.sin(psi), speed * math.sin(gam)]
            e_hat = ep.energy[i] * (1.0 + sv.sigma_energy_rel * z[6])
            obs[i, 0:3], obs[i, 3:6], obs[i, 6] = p_hat[i], v_hat[i], e_hat
            if sens.include_separation:
                obs[i, -1] = ep.dmin[i]
        # K nearest active aircraft within R_local on true distance, then dropout, packed
        for i in range(n):
            if ep.status[i] != ACTIVE:
                continue
            pi = ep.pos[i]
            cands = []
            for j in range(n):
                if j == i or ep.status[j] != ACTIVE:
                    continue
                d = math.dist(pi, ep.pos[j])
                if d <= sens.r_local_m:
                    cands.append((d, j))
            cands.sort()
            slot = 0
            for _, j in cands[:k]:
                if rng.random() < sv.p_dropout:
                    continue
                tau = sv.tau_max_s * rng.random()
                z = rng.standard_normal(3)
                rel = [ep.pos[j][c] - v_hat[j][c] * tau + sv.sigma_pos_neighbor_m * z[c]
                       - p_hat[i][c] for c in range(3)]
                col = 7 + 7 * slot
                obs[i, col:col + 3], obs[i, col + 3:col + 6], obs[i, col + 6] = rel, v_hat[j], tau
                risk[i] += max(0.0, 1.0 - math.sqrt(sum(r * r for r in rel)) / ep.dmin[i])
                nbrs[i][slot] = j
                slot += 1
        return obs, risk, nbrs

    # -------------------------------------------------------------------------- step
    def step(self, ep: Episode, actions: list[int], rng: np.random.Generator):
        """Steps (3)-(9); returns (new Episode, dict of per-agent results)."""
        cfg, kp, cor = self.cfg, self.kp, self.cor
        pn_cfg, dt = cfg.process_noise, kp.dt
        n = len(ep.kind)
        pos = [list(p) for p in ep.pos]
        vel = [list(v) for v in ep.vel]
        energy = list(ep.energy)
        acted = [s == ACTIVE for s in ep.status]
        pw = [0.0] * n
        for i in range(n):
            if not acted[i]:
                continue
            a, kind = actions[i], ep.kind[i]
            af = self.afs[kind]
            v = list(ep.vel[i])
            # (3) the action's effect on the velocity (eq:turn_velocity ... speed bounds)
            if a in (TURN_LEFT, TURN_RIGHT):
                speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
                theta = dynamics.turn_rate(speed, kp.tan_bank[kind], kp.g[kind]) * dt
                if a == TURN_RIGHT:
                    theta = -theta
                c, s = math.cos(theta), math.sin(theta)
                v = [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
            elif a == VERTICAL:
                v = dynamics.vertical_maneuver(np.array(v), kp.gamma_step[kind],
                                               kp.gamma_max[kind]).tolist()
            elif a >= 6:
                v = [kp.speed_factor[a] * c for c in v]
            speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            target = min(max(speed, kp.v_min[kind]), kp.v_max[kind])
            if speed > 0:
                v = [c * (target / speed) for c in v]
            # (6) power of the action at the post-action velocity (eq:power_action_selection)
            v_h, v_z = math.hypot(v[0], v[1]), abs(v[2])
            if a in (TURN_LEFT, TURN_RIGHT):
                pw[i] = float(power.turn_power(af, v_h))
            elif a == VERTICAL and af.gamma_step_deg >= 0:
                pw[i] = float(power.climb_power(af, v_z))
            elif a in (VERTICAL, EMERGENCY_LANDING, CONTROLLED_LANDING):
                pw[i] = float(power.descent_power(af, v_z))
            else:
                pw[i] = float(power.forward_power(af, v_h))
            # (4) process noise and drag, (5) position, (6) energy
            z = rng.standard_normal(9)
            vel[i] = [(1.0 - pn_cfg.drag_coef) * ((v[c] + pn_cfg.sigma_wind_mps * z[c])
                                                  * (1.0 + pn_cfg.sigma_actuator * z[3 + c])
                                                  + pn_cfg.sigma_model_mps * z[6 + c])
                      for c in range(3)]
            pos[i] = [pos[i][c] + vel[i][c] * dt for c in range(3)]
            energy[i] = ep.energy[i] - pw[i] * dt
        # (7) safety on the new positions, among the aircraft that flew
        dist = [[0.0] * n for _ in range(n)]
        los_n, col_n = [0] * n, [0] * n
        los_pair = [[False] * n for _ in range(n)]
        col_pair = [[False] * n for _ in range(n)]
        for i in range(n):
            for j in range(i + 1, n):
                dx, dy, dz = (pos[j][c] - pos[i][c] for c in range(3))
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                dist[i][j] = dist[j][i] = d
                if not (acted[i] and acted[j]):
                    continue
                li, lj = d < ep.dmin[i], d < ep.dmin[j]
                los_n[i] += li
                los_n[j] += lj
                los_pair[i][j] = los_pair[j][i] = li or lj
                if d < cfg.safety.d_col_m:
                    col_n[i] += 1
                    col_n[j] += 1
                    col_pair[i][j] = col_pair[j][i] = True
        # corridor, (8) reward, (9) terminations
        status = list(ep.status)
        out = {k: [0.0] * n for k in ("reward", "alignment")}
        out.update({k: [False] * n for k in ("in_lane", "out_of_corridor", "done")})
        for i in range(n):
            if not acted[i]:
                los_n[i] = col_n[i] = 0
                continue
            kind, lane, p = ep.kind[i], ep.lane[i], np.array(pos[i])
            lwh = cor.lane_coords(p, kind, lane)
            in_lane = bool(cor.in_lane(lwh))
            valid, invalid = (bool(f) for f in cor.exit_status(lwh))
            if cfg.reward.valid_exit_in_lane:
                in_lane = in_lane or valid
            alpha = float(reward.alignment(np.array(vel[i]), cor.d[kind, lane]))
            out["reward"][i] = float(reward.reward(alpha, in_lane, los_n[i], col_n[i],
                                                   cfg.reward))
            out["alignment"][i], out["in_lane"][i] = alpha, in_lane
            out["out_of_corridor"][i] = bool(cor.out_of_corridor(p, kind))
            a = actions[i]
            if col_n[i] > 0 and cfg.safety.collision_ends_flight:
                status[i] = COLLIDED
            elif a == EMERGENCY_LANDING:
                status[i] = EMERGENCY_LANDED
            elif a == CONTROLLED_LANDING:
                status[i] = CONTROLLED_LANDED
            elif energy[i] <= 0:
                status[i] = ENERGY_DEPLETED
            elif valid:
                status[i] = VALID_EXIT
            elif invalid:
                status[i] = INVALID_EXIT
            out["done"][i] = status[i] != ACTIVE
        out.update(los_count=los_n, collision_count=col_n, los_pair=los_pair,
                   collision_pair=col_pair, distance=dist, power=pw, status=status)
        new = Episode(pos=pos, vel=vel, energy=energy, kind=ep.kind, lane=ep.lane,
                      status=status, dmin=ep.dmin)
        return new, out


# ----------------------------------------------------------------------------------------------
# Timing
# ----------------------------------------------------------------------------------------------
def _actions(rng: np.random.Generator, mode: str, steps: int, b: int, n: int) -> np.ndarray:
    if mode == "maintain":
        return np.zeros((steps, b, n), dtype=np.int64)
    return rng.integers(0, 14, (steps, b, n))


def time_vectorised(sim: Simulator, b: int, n: int, mode: str, steps: int, repeats: int
                    ) -> tuple[float, float, float]:
    """(wall seconds per step, CPU seconds per step, mean active fraction): best of
    ``repeats`` fresh runs."""
    best, best_cpu, active = math.inf, math.inf, 0.0
    for r in range(repeats):
        rng = np.random.default_rng(1000 + r)
        st = sim.reset(rng, np.full(b, n // 2), np.full(b, n - n // 2))
        acts = _actions(rng, mode, steps, b, n)
        live = 0
        c0, t0 = time.process_time(), time.perf_counter()
        for t in range(steps):
            sim.observe(st, rng)
            st, res = sim.step(st, acts[t], rng)
            live += int(res.acted.sum())
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
        active = live / (steps * b * n)
    return best / steps, best_cpu / steps, active


def time_loop(sim: Simulator, n: int, mode: str, steps: int, repeats: int) -> float:
    """Seconds per step of one episode of n aircraft under :class:`LoopSim`."""
    loop = LoopSim(sim)
    best = math.inf
    for r in range(repeats):
        rng = np.random.default_rng(1000 + r)
        ep = Episode.of(sim.reset(rng, n // 2, n - n // 2), 0)
        acts = _actions(rng, mode, steps, 1, n)[:, 0].tolist()
        t0 = time.perf_counter()
        for t in range(steps):
            loop.observe(ep, rng)
            ep, _ = loop.step(ep, acts[t], rng)
        best = min(best, time.perf_counter() - t0)
    return best / steps


# ----------------------------------------------------------------------------------------------
# Agreement, noise off
# ----------------------------------------------------------------------------------------------
def check_agreement(b: int = 3, n: int = 24, steps: int = 50, seed: int = 7) -> dict:
    """Loop and vectorised observe + step from the same states, noise off; the largest
    differences over ``steps`` steps of random actions (landings mostly replaced by maintain so
    that most aircraft fly the whole episode), per episode of ``b`` with training thresholds."""
    cfg = EnvConfig().replace(
        surveillance=IDEAL_SURVEILLANCE,
        process_noise=ProcessNoiseConfig(sigma_wind_mps=0.0, sigma_actuator=0.0,
                                         sigma_model_mps=0.0))
    sim = Simulator(cfg)
    loop = LoopSim(sim)
    rng = np.random.default_rng(seed)
    st = sim.reset(rng, np.full(b, n // 2), np.full(b, n - n // 2))
    scale = {0: sim.obs_scale(0), 1: sim.obs_scale(1)}
    worst: dict[str, float] = {}
    mismatches: dict[str, int] = {}

    def diff(name: str, got, ref, rel: bool = False) -> None:
        got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
        d = np.abs(got - ref)
        if rel:
            d = d / np.maximum(np.abs(ref), 1.0)
        worst[name] = max(worst.get(name, 0.0), float(d.max(initial=0.0)))

    def same(name: str, got, ref) -> None:
        mismatches[name] = mismatches.get(name, 0) + int(np.sum(np.asarray(got)
                                                                != np.asarray(ref)))

    for _ in range(steps):
        a = rng.integers(0, 14, st.shape)
        a = np.where(((a == 4) | (a == 5)) & (rng.random(st.shape) < 0.9), 0, a)
        o = sim.observe(st, rng)
        new, res = sim.step(st, a, rng)
        for e in range(b):
            ep = Episode.of(st, e)
            obs_l, risk_l, nbr_l = loop.observe(ep, rng)
            new_l, res_l = loop.step(ep, a[e].tolist(), rng)
            sc = np.stack([scale[k] for k in ep.kind])
            # float32 observation: compared in the policy's scaled units
            diff("obs (scaled, float32)", o.obs[e] * sc, obs_l * sc)
            diff("risk", o.risk[e], risk_l)
            same("neighbors", o.neighbors[e], nbr_l)
            diff("pos (m)", new.pos[e], new_l.pos)
            diff("vel (m/s)", new.vel[e], new_l.vel)
            diff("energy (relative)", new.energy[e], new_l.energy, rel=True)
            diff("power (relative)", res.power[e], res_l["power"], rel=True)
            diff("distance (m)", res.distance[e], res_l["distance"])
            diff("reward", res.reward[e], res_l["reward"])
            diff("alignment", res.alignment[e], res_l["alignment"])
            for f in ("los_count", "collision_count", "los_pair", "collision_pair", "in_lane",
                      "out_of_corridor", "done", "status"):
                same(f, getattr(res, f)[e], res_l[f])
        st = new
    return {"max_abs_diff": worst, "mismatches": mismatches,
            "active_at_end": float(st.active.mean())}


# ----------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--loop-repeats", type=int, default=5)
    ap.add_argument("--no-check", action="store_true", help="skip the agreement check")
    args = ap.parse_args(argv)

    sim = Simulator(EnvConfig())
    print(f"bench_env: cores={os.cpu_count()} numpy={np.__version__} "
          f"load={os.getloadavg()[0]:.2f} repeats={args.repeats} steps={args.steps} "
          "(wall clock, best of repeats; paper surveillance and process noise)")
    header = (f"{'B x N':>8} {'actions':>9} {'active':>6} {'vectorised/s':>13} {'ms/step':>8} "
              f"{'(CPU/s)':>11} {'loop/s':>9} {'ms/step':>8} {'ratio':>7} {'target':>10}")
    print(header)
    print("-" * len(header))
    targets = {(50, 24): 1_000_000, (1, 36): 100_000}
    for (b, n), target in targets.items():
        for mode in ("maintain", "random"):
            sec, cpu, active = time_vectorised(sim, b, n, mode, args.steps, args.repeats)
            sec_l = time_loop(sim, n, mode, args.steps, args.loop_repeats)
            rate, rate_l = b * n / sec, n / sec_l
            ok = "ok" if rate >= target else "MISSED"
            print(f"{f'{b} x {n}':>8} {mode:>9} {active:>6.2f} {rate:>13,.0f} {sec * 1e3:>8.3f} "
                  f"{f'({b * n / cpu:,.0f})':>11} {rate_l:>9,.0f} {sec_l * 1e3:>8.2f} "
                  f"{rate / rate_l:>6.0f}x {target:>9,} {ok}")
    if not args.no_check:
        chk = check_agreement()
        print("\nagreement, loop vs vectorised, noise off (3 x 24, 50 steps from the same states):")
        for name, v in chk["max_abs_diff"].items():
            print(f"  max |diff| {name:<22} {v:.3e}")
        bad = {k: v for k, v in chk["mismatches"].items() if v}
        print(f"  exact fields (neighbors, counts, pairs, flags, status): "
              f"{'all equal' if not bad else bad}")
        tol = {"obs (scaled, float32)": 1e-5, "risk": 1e-5}
        fails = [k for k, v in chk["max_abs_diff"].items() if v > tol.get(k, 1e-9)]
        print(f"  tolerance 1e-9 (float64 state, safety, reward; energy and power relative), "
              f"1e-5 (float32 observation in scaled units, observed risk): "
              f"{'pass' if not fails and not bad else 'FAIL ' + str(fails)}")
        return 0 if not fails and not bad else 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
