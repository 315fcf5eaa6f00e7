"""Rotorcraft power model: one function per power equation of the paper (model §6).

Every function takes an airframe (:class:`aamrepro.config.AirframeConfig`) and a speed ``v``
in m/s, given as a float or an ndarray of any shape, and returns the power in W with the same
shape (a numpy float for a float input). The equations are implemented exactly as the paper
writes them [P eq:forward_power_total ... eq:power_action_selection], including the points the
model keeps on purpose:

- ``P2`` uses the rotor load ``W_r = W / n`` in forward flight too (eq:forward_power_terms12);
- ``P_turn`` sums per-rotor terms over the ``n`` rotors (eq:turn_power_total), which makes it
  ``P_forward + (n - 1) P2``;
- climb and descent add ``P_hover`` to a term that is already about ``W v0`` at ``V = 0``, so
  they are about twice the hover power there (model §17 X6).

Which speed ``V`` is (model §6 [A]): in the forward and turn formulas the horizontal speed
``|v_xy|``; in the vertical formulas (climb, descent, landing) the vertical speed ``|v_z|``.
The caller chooses the instant; the simulator uses the post-action velocity ``v^a`` (after the
action is applied, before process noise; decision D4). ``v0`` is the hover induced
velocity ``sqrt(W / (2 n rho A))`` (:attr:`AirframeConfig.hover_induced_velocity`).

:class:`PowerModel` is the vectorised hot path: it gathers precomputed per-type constants and
selects the power of each agent from its action (eq:power_action_selection).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from aamrepro.config import AirframeConfig

__all__ = [
    "CLIMB",
    "DESCENT",
    "FORWARD",
    "N_ACTIONS",
    "POWER_KIND_NAMES",
    "TURN",
    "FloatOrArray",
    "PowerCoefficients",
    "PowerModel",
    "climb_power",
    "descent_power",
    "forward_power",
    "forward_power_terms",
    "hover_power",
    "hover_power_terms",
    "turn_power",
    "turn_power_terms",
]

FloatOrArray = float | npt.NDArray[np.float64]
"""A speed or power: a float, or an ndarray of any shape."""

# Power kinds of eq:power_action_selection.
FORWARD, TURN, CLIMB, DESCENT = 0, 1, 2, 3
POWER_KIND_NAMES: tuple[str, ...] = ("forward", "turn", "climb", "descent")
N_ACTIONS = 14  # model §8 [X1]


@dataclass(frozen=True)
class PowerCoefficients:
    """The speed-independent constants of one airframe's power equations.

    With ``W`` weight, ``W_r = W/n`` rotor load, ``A`` one rotor's disk area, ``rho`` air
    density, ``delta`` profile drag coefficient, ``s`` solidity, ``C_T`` thrust coefficient,
    ``k`` induced power correction, ``S_par`` / ``S_perp`` the per-rotor flat-plate areas and
    ``v0`` the hover induced velocity. Build with :meth:`of`.
    """

    p_blade: float
    """P1 = P_blade = W^{3/2} / sqrt(n rho A) * delta/8 * s * C_T^{-3/2} (W)."""
    p_induced: float
    """P_induced = (1 + k) W^{3/2} / sqrt(2 n rho A), the prefactor of P3 (W)."""
    c2: float
    """P2 = c2 V^2, c2 = 3/8 delta s sqrt(W_r rho A / C_T) (W s^2/m^2)."""
    c4: float
    """P4 = c4 V^3, c4 = n/2 S_par rho (W s^3/m^3)."""
    inv_2v0sq: float
    """1 / (2 v0^2), so that x = V^2 / (2 v0^2) (s^2/m^2)."""
    n_rotors: int
    """n."""
    half_weight: float
    """W / 2 (N)."""
    c_perp: float
    """n/4 S_perp rho (kg/m), the drag factor of the vertical formulas."""
    s_ratio: float
    """S_perp / A."""
    two_w_nrhoa: float
    """2 W / (n rho A) = 4 v0^2 (m^2/s^2)."""

    @classmethod
    def of(cls, af: AirframeConfig) -> PowerCoefficients:
        """The coefficients of airframe ``af``."""
        w, n, rho, a = af.weight_n, af.n_rotors, af.air_density, af.disk_area_m2
        w_r = af.rotor_load_n
        v0 = af.hover_induced_velocity
        return cls(
            p_blade=w**1.5 / math.sqrt(n * rho * a) * af.profile_drag_coef / 8.0 * af.solidity
            * af.thrust_coef**-1.5,
            p_induced=(1.0 + af.induced_k) * w**1.5 / math.sqrt(2.0 * n * rho * a),
            c2=3.0 / 8.0 * af.profile_drag_coef * af.solidity
            * math.sqrt(w_r * rho * a / af.thrust_coef),
            c4=n / 2.0 * af.s_fp_par_m2 * rho,
            inv_2v0sq=1.0 / (2.0 * v0**2),
            n_rotors=n,
            half_weight=w / 2.0,
            c_perp=n / 4.0 * af.s_fp_perp_m2 * rho,
            s_ratio=af.s_fp_perp_m2 / a,
            two_w_nrhoa=2.0 * w / (n * rho * a),
        )


# --------------------------------------------------------------------------------------------
# Kernels on coefficients (floats or per-agent gathered arrays, broadcast with v)
# --------------------------------------------------------------------------------------------
def _induced_factor(v: np.ndarray, inv_2v0sq: FloatOrArray, v2: np.ndarray | None = None
                    ) -> np.ndarray:
    """sqrt(sqrt(1 + V^4/(4 v0^4)) - V^2/(2 v0^2)) of eq:forward_power_terms34.

    Computed in the algebraically identical form 1 / sqrt(sqrt(1 + x^2) + x) with
    x = V^2 / (2 v0^2): (sqrt(1 + x^2) - x)(sqrt(1 + x^2) + x) = 1. The written difference
    loses all significant digits to cancellation once x is large (it is ~1/(2x) while both
    operands are ~x), the sum does not. (Should x^2 overflow, far beyond any flyable speed, the
    result is 0, the correct limit.) ``v2`` may pass V^2 when the caller has it.
    """
    x = (v * v if v2 is None else v2) * inv_2v0sq
    q = x * x
    if not isinstance(q, np.ndarray):  # scalars
        return 1.0 / np.sqrt(np.sqrt(1.0 + q) + x)
    q += _ONE
    np.sqrt(q, out=q)
    q += x
    np.sqrt(q, out=q)
    return np.divide(_ONE, q, out=q)


_ONE = np.array(1.0)


def _forward_terms(c: PowerCoefficients | _Gathered, v: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    v = np.asarray(v, dtype=np.float64)
    v2 = v * v
    p1 = np.asarray(c.p_blade, dtype=np.float64)
    p2 = c.c2 * v2
    p3 = c.p_induced * _induced_factor(v, c.inv_2v0sq, v2)
    p4 = c.c4 * v2 * v
    return p1, p2, p3, p4


def _vertical(c: PowerCoefficients | _Gathered | _VerticalCoefs, v: np.ndarray, sign: FloatOrArray
              ) -> np.ndarray:
    """eq:vertical_power_up (sign = +1) or eq:vertical_power_down (sign = -1), per element."""
    v2 = v * v
    root = np.sqrt((1.0 + sign * c.s_ratio) * v2 + c.two_w_nrhoa)
    return (c.p_blade + c.p_induced + c.half_weight * v + sign * c.c_perp * v2 * v
            + (c.half_weight + sign * c.c_perp * v2) * root)


def _ret(v_in: FloatOrArray, out: np.ndarray) -> FloatOrArray:
    """Return a numpy float for a scalar input, else an array of the input's shape."""
    if np.ndim(v_in) == 0:
        return np.float64(out)
    return out


# --------------------------------------------------------------------------------------------
# Public functions, one per equation
# --------------------------------------------------------------------------------------------
def forward_power_terms(af: AirframeConfig, v: FloatOrArray
                        ) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray, FloatOrArray]:
    """(P1, P2, P3, P4) of forward flight at horizontal speed ``v`` (m/s), in W.

    eq:forward_power_terms12 and eq:forward_power_terms34:
    P1 = W^{3/2}/sqrt(n rho A) * delta/8 * s * C_T^{-3/2};
    P2 = 3/8 delta s V^2 sqrt(W_r rho A / C_T) with the rotor load W_r = W/n, as written;
    P3 = (1+k) W^{3/2}/sqrt(2 n rho A) * sqrt(sqrt(1 + V^4/(4 v0^4)) - V^2/(2 v0^2))
    (evaluated in a cancellation-free form, see :func:`_induced_factor`);
    P4 = n/2 S_fp,par rho V^3.
    """
    va = np.asarray(v, dtype=np.float64)
    terms = _forward_terms(PowerCoefficients.of(af), va)
    p1, p2, p3, p4 = (_ret(v, np.array(np.broadcast_to(t, va.shape))) for t in terms)
    return p1, p2, p3, p4


def forward_power(af: AirframeConfig, v: FloatOrArray) -> FloatOrArray:
    """P_forward = P1 + P2 + P3 + P4 (W) at horizontal speed ``v`` (m/s).

    eq:forward_power_total with eq:forward_power_terms12/34; used for maintain and speed
    control (eq:power_action_selection).
    """
    va = np.asarray(v, dtype=np.float64)
    p1, p2, p3, p4 = _forward_terms(PowerCoefficients.of(af), va)
    return _ret(v, p1 + p2 + p3 + p4)


def hover_power_terms(af: AirframeConfig) -> tuple[float, float]:
    """(P_blade, P_induced) of eq:hover_power_terms (W).

    P_blade = W^{3/2}/sqrt(n rho A) * delta/8 * s * C_T^{-3/2};
    P_induced = (1+k) W^{3/2}/sqrt(2 n rho A).
    """
    c = PowerCoefficients.of(af)
    return c.p_blade, c.p_induced


def hover_power(af: AirframeConfig) -> float:
    """P_hover = P_blade + P_induced (W), eq:hover_power with eq:hover_power_terms."""
    p_blade, p_induced = hover_power_terms(af)
    return p_blade + p_induced


def climb_power(af: AirframeConfig, v: FloatOrArray) -> FloatOrArray:
    """P_vertical^up (W) at vertical speed ``v`` = |v_z| (m/s), eq:vertical_power_up.

    P_hover + W V/2 + n/4 S_perp rho V^3
    + (W/2 + n/4 S_perp rho V^2) sqrt((1 + S_perp/A) V^2 + 2W/(n rho A)).
    As written: at V = 0 this is P_hover + W v0, about twice P_hover (model §17 X6).
    """
    va = np.asarray(v, dtype=np.float64)
    return _ret(v, _vertical(PowerCoefficients.of(af), va, 1.0))


def descent_power(af: AirframeConfig, v: FloatOrArray) -> FloatOrArray:
    """P_vertical^down (W) at vertical speed ``v`` = |v_z| (m/s), eq:vertical_power_down.

    P_hover + W V/2 - n/4 S_perp rho V^3
    + (W/2 - n/4 S_perp rho V^2) sqrt((1 - S_perp/A) V^2 + 2W/(n rho A)).
    Used for descent and both landings (eq:power_action_selection). As written (model §17 X6).
    """
    va = np.asarray(v, dtype=np.float64)
    return _ret(v, _vertical(PowerCoefficients.of(af), va, -1.0))


def turn_power_terms(af: AirframeConfig, v: FloatOrArray
                     ) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray, FloatOrArray]:
    """Per-rotor (P1,r, P2,r, P3,r, P4,r) of turning flight (W) at horizontal speed ``v``.

    eq:turn_power_terms12 and eq:turn_power_terms34, all with the rotor load W_r = W/n:
    P1,r = delta/8 rho^{-1/2} s A^{-1/2} C_T^{-3/2} W_r^{3/2};
    P2,r = 3/8 delta s V^2 sqrt(W_r rho A / C_T);
    P3,r = (1+k) W_r^{3/2}/sqrt(2 rho A) * sqrt(sqrt(1 + V^4/(4 v0^4)) - V^2/(2 v0^2));
    P4,r = 1/2 S_fp,par rho V^3.
    Every rotor carries the same load, so the n terms of eq:turn_power_total are equal.
    """
    va = np.asarray(v, dtype=np.float64)
    w_r, rho, a = af.rotor_load_n, af.air_density, af.disk_area_m2
    p1 = (af.profile_drag_coef / 8.0 * rho**-0.5 * af.solidity * a**-0.5
          * af.thrust_coef**-1.5 * w_r**1.5)
    p2 = 3.0 / 8.0 * af.profile_drag_coef * af.solidity * va * va * math.sqrt(
        w_r * rho * a / af.thrust_coef)
    p3 = ((1.0 + af.induced_k) * w_r**1.5 / math.sqrt(2.0 * rho * a)
          * _induced_factor(va, 1.0 / (2.0 * af.hover_induced_velocity**2)))
    p4 = 0.5 * af.s_fp_par_m2 * rho * va**3
    return (_ret(v, np.full(va.shape, p1)), _ret(v, p2), _ret(v, p3), _ret(v, p4))


def turn_power(af: AirframeConfig, v: FloatOrArray) -> FloatOrArray:
    """P_turn = sum over the n rotors of (P1,r + P2,r + P3,r + P4,r) (W), eq:turn_power_total.

    At horizontal speed ``v`` (m/s). Since P1, P3 and P4 of forward flight equal n times their
    per-rotor terms while P2 already uses W_r, P_turn = P_forward + (n - 1) P2.
    """
    p1, p2, p3, p4 = turn_power_terms(af, v)
    return _ret(v, af.n_rotors * (np.asarray(p1) + np.asarray(p2) + np.asarray(p3)
                                  + np.asarray(p4)))


# --------------------------------------------------------------------------------------------
# Vectorised hot path
# --------------------------------------------------------------------------------------------
class _Gathered(NamedTuple):
    """PowerCoefficients fields gathered per agent (arrays of the agents' shape)."""

    p_blade: np.ndarray
    p_induced: np.ndarray
    c2: np.ndarray
    c4: np.ndarray
    inv_2v0sq: np.ndarray
    n_rotors: np.ndarray
    half_weight: np.ndarray
    c_perp: np.ndarray
    s_ratio: np.ndarray
    two_w_nrhoa: np.ndarray


_FIELDS: tuple[str, ...] = _Gathered._fields


class _VerticalCoefs(NamedTuple):
    """The fields of :class:`PowerCoefficients` that :func:`_vertical` reads, per agent."""

    p_blade: np.ndarray
    p_induced: np.ndarray
    half_weight: np.ndarray
    c_perp: np.ndarray
    s_ratio: np.ndarray
    two_w_nrhoa: np.ndarray


class PowerModel:
    """Per-agent power of eq:power_action_selection for the two aircraft types.

    Built from ``(uav, evtol)`` airframes, type index ``UAV = 0``, ``EVTOL = 1``. It holds the
    :class:`PowerCoefficients` of both types as one ``(10, 2)`` table (``coef_table``, rows in
    the order of the dataclass fields; ``coef[name]`` gives a row) and the read-only table
    ``power_kind_table`` (2 x 14) mapping (type, action) to a power kind
    (``FORWARD``, ``TURN``, ``CLIMB``, ``DESCENT``):

    - 0 maintain and 6-13 speed control: forward power at the horizontal speed;
    - 1, 2 turn: turn power at the horizontal speed;
    - 3 vertical maneuver: climb power at |v_z| if the type's ``gamma_step_deg`` >= 0
      (eVTOL, +3 deg), descent power at |v_z| if it is < 0 (UAV, -3 deg);
    - 4, 5 emergency / controlled landing: descent power at |v_z|.
    """

    def __init__(self, uav: AirframeConfig, evtol: AirframeConfig) -> None:
        self.airframes: tuple[AirframeConfig, AirframeConfig] = (uav, evtol)
        coefs = (PowerCoefficients.of(uav), PowerCoefficients.of(evtol))
        table = np.array([[float(getattr(c, name)) for c in coefs] for name in _FIELDS])
        table.setflags(write=False)
        self.coef_table: npt.NDArray[np.float64] = table
        self.coef: dict[str, npt.NDArray[np.float64]] = {
            name: table[i] for i, name in enumerate(_FIELDS)
        }
        kinds = np.full((2, N_ACTIONS), FORWARD, dtype=np.int8)
        kinds[:, [1, 2]] = TURN
        for t, af in enumerate(self.airframes):
            kinds[t, 3] = CLIMB if af.gamma_step_deg >= 0 else DESCENT
        kinds[:, [4, 5]] = DESCENT
        kinds.setflags(write=False)
        self.power_kind_table: npt.NDArray[np.int8] = kinds

    def power_kind(self, kind: npt.ArrayLike, action: npt.ArrayLike) -> npt.NDArray[np.int8]:
        """The power kind (``FORWARD`` ... ``DESCENT``) of each (type, action) pair.

        Raises ``ValueError`` for a type outside {0, 1} or an action outside 0-13.
        """
        k = np.asarray(kind, dtype=np.intp)
        a = np.asarray(action, dtype=np.intp)
        if k.size and (k.min() < 0 or k.max() > 1):
            raise ValueError("kind must be 0 (UAV) or 1 (eVTOL)")
        if a.size and (a.min() < 0 or a.max() >= N_ACTIONS):
            raise ValueError(f"action must be in 0..{N_ACTIONS - 1}; mask inactive agents first")
        return self.power_kind_table[k, a]

    def _gather(self, kind: np.ndarray) -> _Gathered:
        return _Gathered(*self.coef_table[:, kind])

    def all_powers(self, kind: npt.ArrayLike, v_h: npt.ArrayLike, v_z: npt.ArrayLike
                   ) -> npt.NDArray[np.float64]:
        """Forward, turn, climb and descent power (W), stacked on a new leading axis of 4.

        ``v_h`` the horizontal speed, ``v_z`` the vertical velocity (its magnitude is used);
        all broadcast with ``kind`` (type index). For diagnostics; the hot path is
        :meth:`action_power`.
        """
        k = np.asarray(kind, dtype=np.intp)
        vh = np.abs(np.asarray(v_h, dtype=np.float64))
        vz = np.abs(np.asarray(v_z, dtype=np.float64))
        shape = np.broadcast_shapes(k.shape, vh.shape, vz.shape)
        c = self._gather(k)
        p1, p2, p3, p4 = _forward_terms(c, vh)
        fwd = p1 + p2 + p3 + p4
        turn = fwd + (c.n_rotors - 1.0) * p2
        out = (fwd, turn, _vertical(c, vz, 1.0), _vertical(c, vz, -1.0))
        return np.stack([np.broadcast_to(p, shape) for p in out])

    def gather(self, kind: npt.ArrayLike) -> _Gathered:
        """Per-agent coefficients of ``kind`` (cache them while the types do not change)."""
        return self._gather(np.asarray(kind, dtype=np.intp))

    def action_power(self, kind: npt.ArrayLike, action: npt.ArrayLike, v_h: npt.ArrayLike,
                     v_z: npt.ArrayLike, gathered: _Gathered | None = None
                     ) -> npt.NDArray[np.float64]:
        """Power (W) of each agent for its action, eq:power_action_selection.

        ``kind`` type index (0 UAV, 1 eVTOL), ``action`` the 0-13 action index of model §8,
        ``v_h`` the horizontal speed |v_xy| and ``v_z`` the vertical velocity (m/s; |v_z| is
        used), all broadcast to one shape, which the result has. The speeds are whatever the
        caller passes. ``gathered`` may pass :meth:`gather` of ``kind`` to skip the per-call
        gather. Fully vectorised, no loop over agents (:meth:`grouped_power`). Inactive agents
        must be given a valid action (for example 0) and masked by the caller.
        """
        k = np.asarray(kind, dtype=np.intp)
        pk = self.power_kind(k, action)
        c = gathered if gathered is not None else self._gather(k)
        shape = pk.shape
        m = pk.size
        c = _Gathered(*(np.broadcast_to(np.asarray(f, dtype=np.float64), shape).reshape(m)
                        for f in c))
        vh = np.broadcast_to(np.asarray(v_h, dtype=np.float64), shape).reshape(m)
        vz = np.broadcast_to(np.asarray(v_z, dtype=np.float64), shape).reshape(m)
        pkf = pk.reshape(m)
        turn = np.flatnonzero(pkf == TURN)
        vert = np.flatnonzero(pkf >= CLIMB)
        sign = np.where(pkf[vert] == CLIMB, 1.0, -1.0)
        return self.grouped_power(vh, vz, c, turn, vert, sign).reshape(shape)

    def grouped_power(self, v_h: np.ndarray, v_z: np.ndarray, gathered: _Gathered,
                      turn: np.ndarray, vertical: np.ndarray, vertical_sign: np.ndarray
                      ) -> npt.NDArray[np.float64]:
        """eq:power_action_selection for flat (M,) agents whose groups the caller knows.

        ``v_h`` (M,) horizontal speeds (>= 0), ``v_z`` (M,) vertical velocities (|v_z| is
        used); ``gathered`` the per-agent
        coefficients (fields of shape (M,)); ``turn`` the indices of the agents flying the turn
        formula; ``vertical`` those flying a vertical formula, with ``vertical_sign`` +1 for
        climb (eq:vertical_power_up) and -1 for descent (eq:vertical_power_down). Everyone else
        flies forward (eq:forward_power_total). The simulator's hot path: the forward power of
        everyone, then the turn term ((n - 1) P2) and the vertical formulas on their members
        only.
        """
        c = gathered
        p1, p2, p3, p4 = _forward_terms(c, v_h)
        out = p1 + p2
        out += p3
        out += p4
        if turn.size:
            out[turn] += (c.n_rotors[turn] - 1.0) * p2[turn]
        if vertical.size:
            cv = _VerticalCoefs(c.p_blade[vertical], c.p_induced[vertical],
                                c.half_weight[vertical], c.c_perp[vertical],
                                c.s_ratio[vertical], c.two_w_nrhoa[vertical])
            out[vertical] = _vertical(cv, np.abs(v_z[vertical]), vertical_sign)
        return out
