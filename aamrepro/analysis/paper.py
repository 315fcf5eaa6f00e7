"""The paper's reported numbers that the package compares against (model §16), in one place.

Quoted from the paper's §Results and §Conclusion (tab:testing_reward_stability for T5), its
action table (tab:action_space, T1), its network (T2) and its training hyper-parameters
(tab:training_hyperparameters, T3). The claim texts (:mod:`aamrepro.analysis.claims`) and the
tables' "paper" columns (:mod:`aamrepro.presentation.plots`) are generated from these values, so a
number of the paper is written here only. No dependency beyond the standard library, so the
report, the plots and the notebooks can all import it without depending on one another.
"""

from __future__ import annotations

from typing import Any

__all__ = ["PAPER_T5", "PAPER", "PAPER_STABLE_CV", "PAPER_ACTIONS", "PAPER_NETWORK",
           "PAPER_TRAINING"]

#: T5 = tab:testing_reward_stability: (N, s) -> (mean reward, std, CV %, stable).
PAPER_T5: dict[tuple[int, float], tuple[float, float, float, bool]] = {
    (4, 175.0): (1146.962, 74.694, 6.512, True),
    (6, 150.0): (1231.422, 69.946, 5.680, True),
    (16, 150.0): (2363.857, 81.233, 3.436, True),
    (18, 150.0): (2006.712, 71.497, 3.563, True),
    (20, 150.0): (2454.078, 87.355, 3.560, True),
    (24, 150.0): (2188.306, 86.455, 3.951, True),
}

PAPER: dict[str, Any] = {
    # C1: "No collision occurred in any scenario except the case with 14 agents and a 350 m
    # minimum-separation threshold, where one collision was recorded."
    "C1": {"collisions": 1, "where": [(14, 350.0)]},
    # C2: "No emergency landing or controlled landing action was selected."
    "C2": {"landing_actions": 0},
    # C3: "LOS events generally increased with aircraft density ... also increased as the
    # minimum-separation threshold became larger" (figLOS).
    "C3": {"rises_with_n": True, "rises_with_s": True},
    # C4: "The 1-s category remained the largest in every case" (fig_los_duration_frequency).
    "C4": {"one_second_largest_share": 1.0},
    # C5 / C6: fig_action_selection, §Action Selection and LOS Characteristics.
    "C5": {"maintain": 0.79, "turn": 0.07, "vertical": 0.12, "landing": 0.0, "speed": 0.02},
    "C6": {"maintain": 0.29, "turn": 0.33, "vertical": 0.13, "landing": 0.0, "speed": 0.25},
    # C7: "Turning produced a slightly greater average LOS-risk reduction than vertical
    # maneuvering" (§Conclusion).
    "C7": {"turn_beats_vertical": True},
    # C8: the table's six (model X4).
    "C8": sorted(PAPER_T5),
    # C9: "The CV values ranged from 3.436% to 6.512%" (all < 10 %).
    "C9": {"cv_min": 0.03436, "cv_max": 0.06512, "all_stable": True},
    # C10: "approximately -20,000" at the start; "relative change ... approximately 2.76%".
    "C10": {"ma_start": -20_000.0, "rel_change": 0.0276, "tol": 0.03, "episodes": 20_000},
    # C11: the mean test rewards of T5.
    "C11": {k: v[0] for k, v in PAPER_T5.items()},
    # C12: "Corridor-boundary violations were more closely related to aircraft density than to
    # the minimum-separation threshold."
    "C12": {"n_more_than_s": True},
}

#: The paper's stability threshold on the test-reward CV (§Results: "all < 10 %"; model §14).
PAPER_STABLE_CV: float = 0.10

#: The paper's Table (tab:action_space) descriptions, in code order 0-13 (model §8, X2).
PAPER_ACTIONS: tuple[str, ...] = (
    "Maintain current heading and speed",
    "Turn left",
    "Turn right",
    "Vertical maneuver",
    "Emergency landing",
    "Controlled landing",
    "Decrease current speed by 5%",
    "Decrease current speed by 10%",
    "Decrease current speed by 15%",
    "Decrease current speed by 20%",
    "Increase current speed by 5%",
    "Increase current speed by 10%",
    "Increase current speed by 15%",
    "Increase current speed by 20%",
)

#: T2: the paper's network, layer sizes (eq:state_dimension gives 28 inputs; the DQN section's
#: output layer says 6, model X1/X5).
PAPER_NETWORK: dict[str, Any] = {"input": 28, "hidden": (128, 128), "output": 6}

#: T3 = tab:training_hyperparameters (and §Training for the convergence check: a 100-episode
#: moving average at episode 19,990 against 20,000, relative change below 3 %).
PAPER_TRAINING: dict[str, Any] = {
    "episodes": 20_000, "horizon": 50, "batch_size": 64, "lr": 1e-4, "gamma": 0.99,
    "buffer_capacity": 50_000, "target_sync_episodes": 50, "hidden": (128, 128),
    "optimiser": "Adam", "seed": 42, "parallel_episodes": 1,
    "convergence_window": 100, "convergence_lag": 10, "convergence_tol": 0.03,
}
