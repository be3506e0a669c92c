"""The paper's ant colony family: one engine, four faithful configurations and three readings.

Seven planners are registered with :func:`acoplan.plan`. The paper's four:

==============================  =================================================================
``aco-traditional``             fixed alpha, beta; eta = 1/(D Q); constant rho; deposit C/L_k by
                                every ant that reached the goal
``aco-heuristic``               + dynamic alpha(R), beta(R) (Eq.2, 3) and the improved heuristic
                                eta = S (1/D)(1/Q) chi (Eq.4-9)
``aco-heuristic-evaporation``   + the normally distributed evaporation factor rho (Eq.13)
``aco-proposed``                + the local pheromone update after every move (Eq.10): the full method
==============================  =================================================================

and three readings of the same text (``docs/aco.md`` quotes the text each one reads and
reports what each changes):

==============================  =================================================================
``aco-proposed-heading``        aco-proposed with theta (Eq.8) at the current node (``theta_mode="heading"``)
``aco-proposed-ranges``         aco-proposed with alpha, beta in the ranges the text calls best
                                (``schedule="ranges"``: alpha 1.5 -> 2.5, beta 10 -> 8)
``aco-best``                    the strongest colony built from the paper's parts plus the standard
                                ACS / MMAS rules below, chosen by ``benchmarks.study_aco`` on
                                generated worlds
==============================  =================================================================

Each is an :class:`ACOConfig` (``TRADITIONAL``, ``HEURISTIC``,
``HEURISTIC_EVAPORATION``, ``PROPOSED``, ``PROPOSED_HEADING``,
``PROPOSED_RANGES``, ``BEST``; by planner name ``CONFIGS`` holds the four
faithful ones, ``READINGS`` the three others, ``PLANNER_CONFIGS`` all seven).
A user config goes in with ``plan(sc, "aco-proposed", config=dataclasses.replace(PROPOSED, n_ants=50))``.

The paper's equations
---------------------
=======  ==========================================================================  =====================
Eq.      formula                                                                     code
=======  ==========================================================================  =====================
1        p = tau^alpha(R) eta^beta(R) / sum_allowed tau^alpha(R) eta^beta(R)         :func:`transition_probabilities`
2        alpha(R) = a / (1 + vartheta exp(R / R_max))                                :func:`alpha_schedule`
3        beta(R)  = b / (1 + vartheta exp(-R / R_max))                               :func:`beta_schedule`
4        eta = S (1/D) (1/Q) chi                                                     :func:`heuristic_eta`
5        D = |node_a - node_{a+1}|  (cells)                                          ``_fill_node``
6        Q = |node_E - node_{a+1}|  (cells)                                          ``_fill_node``
7        chi = omega / (theta + (1/n) sum_{u in w(i)} theta_iu)                      :func:`angle_factor`
8        theta = arccos(P_aE . P_{a+1}E / (|P_aE| |P_{a+1}E|))  (``theta_mode``)     :func:`spatial_angle`
9        omega = omega0 + (1 - omega0) g / f                                         :func:`omega_coefficient`
10       tau = (1 - varsigma) tau + varsigma tau0   (local, after each move)         :func:`local_update`, kernel
11       tau = (1 - rho) tau + rho dtau             (global, after all ants)         :func:`global_update`, kernel
12       dtau = sum_k C / L_k  over the ants k whose path holds the node             :func:`deposit`, kernel
13       rho = psi / (sqrt(2 pi) sigma) exp(-(x - mu)^2 / (2 sigma^2))               :func:`normal_rho`
=======  ==========================================================================  =====================

Defaults are the paper's table: a = 3, b = 5, C = 1, omega0 = 0.25,
vartheta = 1.36, varsigma = 0.5, tau0 = 1.2, psi = 300, sigma = 1, mu = 0.

Standard rules beyond the paper (off in the four faithful configurations)
-------------------------------------------------------------------------
==========================  =====================================================  =========================
rule                        definition                                             code
==========================  =====================================================  =========================
q0 (ACS)                    with probability q0 take the candidate of largest      ``ACOConfig.q0``
                            tau^alpha eta^beta, else draw by Eq.1
who deposits (ACS, MMAS)    Eq.12's sum over all finished ants, the iteration's    ``deposit_rule``,
                            best, the best so far, or MMAS's schedule from the     :func:`deposit_schedule`
                            iteration best to the best so far
tau bounds (MMAS)           tau in [tau_min, tau_max]; tau_max = C / L_bs, the     ``tau_bounds``, ``p_best``,
                            fixed point of Eq.11 under the best-so-far deposit;    :func:`mmas_bounds`
                            tau_min = tau_max (1 - p^(1/n)) / ((avg - 1) p^(1/n))
tube step (local search)    the iteration-best ant's path replaced by the exact    ``tube_radius``,
                            shortest path within +-r cells of it                   :mod:`acoplan.aco_tube`
==========================  =====================================================  =========================

Choices the paper does not make
-------------------------------
All are :class:`ACOConfig` fields; ``docs/aco.md`` has the reasoning and the measurements.

* **Colony and budget**: 30 ants, R_max = 100 iterations, no early stop.
  Pheromone lives on grid nodes (the paper's tau_ijk), one float per node.
* **Traditional ACO**: alpha = 1, beta = 2, rho = 0.1, eta = 1/(D Q)
  (``traditional_heuristic`` "D" or "Q" for 1/D or 1/Q); Eq.11 with the
  constant rho, Eq.12 by every ant that finished.
* **R in Eq.2-3** is the 1-based iteration number, 1..R_max: as printed
  (``schedule="printed"``) alpha falls 1.264 -> 0.639 and beta rises
  2.131 -> 3.333; ``"prose"`` swaps the exponents' signs (alpha 1.279 -> 2.000,
  beta 2.106 -> 1.065), the direction the text describes; ``"ranges"`` moves
  linearly from ``alpha_range[0]`` to ``alpha_range[1]`` and from
  ``beta_range[0]`` to ``beta_range[1]`` (1.5 -> 2.5 and 10 -> 8, the ranges
  the text calls best, in the text's direction).
* **rho (Eq.13)**: x is the distance in cells from a node to the
  iteration-best path (in its plane on the layered graph, to the nearest path
  node on the 26-grid); rho is clipped to [rho_min, rho_max] = [0.05, 0.95]
  (Eq.13 gives rho(0) = 119.7). rho_min when no ant finished.
* **Degenerate values and units**: chi's denominator gets ``chi_eps`` = 1e-6
  rad; D and Q are in cells (metres / mean cell edge), floored at
  ``dist_min_cells`` = 0.5; L_k in Eq.12 is in units of the straight
  start->goal distance.
* **omega (Eq.9)**: g is the layer the ant steps into, f = n_layers - 1 (on
  the 26-grid g/f is the progress fraction). omega is the same for every
  candidate of a step, so it cancels in Eq.1; the kernel leaves it out.
* **theta (Eq.8)** (``theta_mode``): ``"printed"`` is the angle at the goal
  between P_aE and P_{a+1}E; ``"heading"`` the angle at the current node a
  between the step and a->E; ``"auto"`` is printed on the layered graph,
  heading on the 26-grid (where the printed reading is 0 for a step straight
  away from the goal, and no ant finishes). Evaluated as
  atan2(|u x v|, u . v); theta = 0 if a vector vanishes; the mean in Eq.7
  runs over the node's candidates with edge_ok true.
* **S (Eq.4)**: 1 when the edge is certified free and the goal can still be
  reached from the candidate (``prune_dead_ends=True``); ``False`` is bare
  edge freedom.
* **"Optimal iterations"**: the first iteration (1-based) whose best-so-far
  equals the run's final best.
* **Dead ends**: an ant with no feasible candidate (or on the last plane
  without a goal link; on the 26-grid out of ``max_steps`` moves or boxed in
  by its visited set) is dropped from that iteration's deposit and counted in
  ``history[i]["dead_ends"]``. When the straight segment start->goal is free
  it is returned at once.
* **26-grid mode** (``graph="grid26"``): each ant keeps a visited set and
  stops after ``max_steps`` moves (default 4 x the Chebyshev distance + 20).
  The tube step is not applied there (``info["tube_applied"]`` is False).
* **The standard rules**: the q0 draw applies to every decision (the start
  step too) and draws its uniform number only when q0 > 0; ties of the
  largest weight go to the first candidate in direction order. The deposit
  rules change who enters Eq.12 and nothing else (Eq.11 with Eq.13's rho
  stays the update). tau bounds are set from the first finished ant on and
  whenever the best so far improves (n = the number of decisions of a path:
  n_layers on the layered graph, Chebyshev distance + 1 on the 26-grid;
  avg = the number of directions, (2k+1)^2 or 26; p_best = 0.05), clip the
  result of every local and global update, and are applied to the initial
  tau0 when first set. The tube step replaces the iteration-best ant's path
  (and its length, in the iteration's best and mean) before the deposit.

Implementation
--------------
One numba kernel runs the whole colony, all iterations, ants one after the
other (so each ant's local updates are seen by the next ant). The static part
of log(eta) per (node, direction) is computed lazily the first time an ant
stands on a node and kept in a compact cache (rows only for visited nodes)
that lives as long as the graph. Pheromone is kept as log(tau) - G, with G a
global log-evaporation offset: evaporating the untouched nodes is one
addition to G per iteration, and only the deposited or near-best nodes are
visited; with tau bounds the lower bound is applied when a value is read
(exactly equivalent to clipping every node, since tau_min never decreases).
Random numbers come from numba's generator seeded inside the kernel with a
number drawn from ``numpy.random.default_rng(seed)``: the same seed gives the
same path and history. ``benchmarks/perf_reference.py`` holds a plain-Python
colony from the pure formulas that reproduces the kernel exactly.

Result
------
``PlanResult.iterations`` is the optimal iteration; ``history`` holds one dict
per iteration: ``iteration`` (1-based), ``best_so_far_m``,
``iteration_best_m`` and ``mean_m`` (over the ants that finished; inf when
none did), ``finished`` and ``dead_ends`` (they sum to the number of ants).
``time_s`` is the colony's time (graph construction is ``graph_time_s``);
``info`` has ants, iterations_run, ant_steps, ant_steps_per_s (of the
kernel), the config name and its fields, the dead-end totals, theta_mode
(the reading used, "auto" resolved), and for the tube step tube_applied,
tube_improved (iterations in which it shortened the iteration's best) and
tube_gain_m (the sum of those gains).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from .aco_tube import _tube_dp, check_layout
from .grid import no_link_message
from .planning import PlanResult, _no_path, register_planner

__all__ = [
    "ACOConfig", "TRADITIONAL", "HEURISTIC", "HEURISTIC_EVAPORATION", "PROPOSED", "CONFIGS",
    "PROPOSED_HEADING", "PROPOSED_RANGES", "BEST", "READINGS", "PLANNER_CONFIGS", "deposit_schedule", "mmas_bounds",
    "alpha_schedule", "beta_schedule", "omega_coefficient", "spatial_angle", "angle_factor",
    "heuristic_eta", "normal_rho", "transition_probabilities", "local_update", "global_update",
    "deposit", "run_aco", "node_log_eta", "theta_mode_for",
]

_SCHEDULES = ("printed", "prose", "ranges")
_DEPOSIT_RULES = ("all", "iteration-best", "best-so-far", "mmas")
# who deposits in one iteration (kernel codes)
_W_ALL, _W_ITERATION_BEST, _W_BEST_SO_FAR = 0, 1, 2
_THETA_MODES = ("auto", "printed", "heading")
_TRAD_HEURISTICS = ("DQ", "D", "Q")
# heuristic kinds of the kernel
_K_IMPROVED, _K_DQ, _K_D, _K_Q = 0, 1, 2, 3


# ----------------------------------------------------------------------------- config
#: the largest colony tables (bytes) a run allocates
MAX_COLONY_BYTES = 4 * 2**30


@dataclass(frozen=True)
class ACOConfig:
    """One ACO configuration. Defaults: the paper's table and the full method.

    Attributes
    ----------
    name : label carried into ``PlanResult.info["config"]``
    n_ants, n_iterations : colony size and R_max (not in the paper: 30, 100)
    alpha, beta : fixed exponents, used when ``dynamic_factors`` is False
    dynamic_factors : Eq.2-3 instead of the fixed alpha, beta
    schedule : "printed" (Eq.2-3 as printed), "prose" (exponent signs swapped) or "ranges"
        (linear from ``alpha_range[0]`` to ``alpha_range[1]`` and ``beta_range[0]`` to
        ``beta_range[1]`` over R = 1..R_max)
    a, b, vartheta : constants of Eq.2-3
    alpha_range, beta_range : (value at R = 1, value at R = R_max) of ``schedule="ranges"``
    improved_heuristic : Eq.4 with the angle factor; else ``traditional_heuristic``
    traditional_heuristic : "DQ" (1/(D Q)), "D" (1/D) or "Q" (1/Q)
    omega0 : Eq.9
    theta_mode : which angle Eq.7-8's theta is (see the module docstring): "printed"
        (Eq.8 as printed: at the goal, between P_aE and P_{a+1}E), "heading" (at the
        current node, between the step a->a+1 and a->E) or "auto" (default: printed
        on the layered graph, heading on the 26-grid)
    chi_eps : added to chi's denominator (rad)
    dist_min_cells : floor of D and Q (cells)
    normal_evaporation : Eq.13 instead of the constant ``rho_constant``
    rho_constant : the constant evaporation factor
    psi, sigma, mu : Eq.13
    rho_min, rho_max : clipping of Eq.13's rho
    local_update : Eq.10 after each move
    varsigma, tau0 : Eq.10 (tau0 is also the initial pheromone)
    C : Eq.12
    max_steps : moves per ant on the 26-grid (None: 4 x Chebyshev distance + 20);
        the layered graph always allows exactly its n_layers planes
    prune_dead_ends : S = 0 also for candidates from which the goal cannot be reached
        (default; False = S from edge_ok alone, see the module docstring)
    q0 : ACS's pseudo-random-proportional rule: with probability q0 an ant takes the
        candidate of largest tau^alpha eta^beta, else it draws by Eq.1 (0: Eq.1 alone)
    deposit_rule : who enters Eq.12: "all" finished ants (the paper), the "iteration-best"
        ant, the "best-so-far" ant, or "mmas" (:func:`deposit_schedule`)
    tau_bounds : MMAS's bounds tau_min <= tau <= tau_max (:func:`mmas_bounds`)
    p_best : MMAS's p_best in the tau_min rule
    tube_radius : the local improvement step: each iteration's best ant is replaced by the
        shortest path within +-tube_radius cells of it (layered graph; 0 = off)
    """

    name: str = "aco-proposed"
    n_ants: int = 30
    n_iterations: int = 100
    alpha: float = 1.0
    beta: float = 2.0
    dynamic_factors: bool = True
    schedule: str = "printed"
    a: float = 3.0
    b: float = 5.0
    vartheta: float = 1.36
    improved_heuristic: bool = True
    traditional_heuristic: str = "DQ"
    omega0: float = 0.25
    theta_mode: str = "auto"
    chi_eps: float = 1e-6
    dist_min_cells: float = 0.5
    normal_evaporation: bool = True
    rho_constant: float = 0.1
    psi: float = 300.0
    sigma: float = 1.0
    mu: float = 0.0
    rho_min: float = 0.05
    rho_max: float = 0.95
    local_update: bool = True
    varsigma: float = 0.5
    tau0: float = 1.2
    C: float = 1.0
    max_steps: int | None = None
    prune_dead_ends: bool = True
    alpha_range: tuple = (1.5, 2.5)
    beta_range: tuple = (10.0, 8.0)
    q0: float = 0.0
    deposit_rule: str = "all"
    tau_bounds: bool = False
    p_best: float = 0.05
    tube_radius: int = 0

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        def bad(field_name, msg):
            raise ValueError(f"ACOConfig.{field_name}: {msg} (got {getattr(self, field_name)!r})")

        def number(field_name):
            v = getattr(self, field_name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                bad(field_name, "must be a finite number")
            return float(v)

        def integer(field_name, lo):
            v = getattr(self, field_name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                bad(field_name, f"must be an integer >= {lo}")

        if not isinstance(self.name, str) or not self.name:
            bad("name", "must be a non-empty string")
        integer("n_ants", 1)
        integer("n_iterations", 1)
        if self.max_steps is not None:
            integer("max_steps", 1)
        integer("tube_radius", 0)
        for f in ("dynamic_factors", "improved_heuristic", "normal_evaporation", "local_update",
                  "prune_dead_ends", "tau_bounds"):
            if not isinstance(getattr(self, f), bool):
                bad(f, "must be True or False")
        if self.schedule not in _SCHEDULES:
            bad("schedule", f"must be one of {_SCHEDULES}")
        if self.theta_mode not in _THETA_MODES:
            bad("theta_mode", f"must be one of {_THETA_MODES}")
        if self.traditional_heuristic not in _TRAD_HEURISTICS:
            bad("traditional_heuristic", f"must be one of {_TRAD_HEURISTICS}")
        if self.deposit_rule not in _DEPOSIT_RULES:
            bad("deposit_rule", f"must be one of {_DEPOSIT_RULES}")
        for f in ("alpha_range", "beta_range"):
            v = getattr(self, f)
            if not isinstance(v, tuple) or len(v) != 2 or not all(
                    not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x) and x >= 0
                    for x in v):
                bad(f, "must be a tuple of two finite numbers >= 0 (the values at R = 1 and R = R_max)")
        if not 0.0 <= number("q0") <= 1.0:
            bad("q0", "must be in [0, 1]")
        if not 0.0 < number("p_best") < 1.0:
            bad("p_best", "must be in (0, 1)")
        for f in ("alpha", "beta"):
            if number(f) < 0:
                bad(f, "must be >= 0")
        for f in ("a", "b", "C", "tau0", "psi", "sigma", "chi_eps", "dist_min_cells"):
            if number(f) <= 0:
                bad(f, "must be > 0")
        if number("vartheta") < 0:
            bad("vartheta", "must be >= 0")
        number("mu")
        if not 0.0 <= number("omega0") <= 1.0:
            bad("omega0", "must be in [0, 1]")
        if not 0.0 <= number("varsigma") <= 1.0:
            bad("varsigma", "must be in [0, 1]")
        if not 0.0 < number("rho_constant") < 1.0:
            bad("rho_constant", "must be in (0, 1)")
        if not 0.0 < number("rho_min") < 1.0:
            bad("rho_min", "must be in (0, 1)")
        if not 0.0 < number("rho_max") < 1.0:
            bad("rho_max", "must be in (0, 1)")
        if self.rho_min > self.rho_max:
            bad("rho_min", f"must not exceed rho_max = {self.rho_max}")


PROPOSED = ACOConfig(name="aco-proposed")
HEURISTIC_EVAPORATION = dataclasses.replace(PROPOSED, name="aco-heuristic-evaporation", local_update=False)
HEURISTIC = dataclasses.replace(HEURISTIC_EVAPORATION, name="aco-heuristic", normal_evaporation=False)
TRADITIONAL = dataclasses.replace(HEURISTIC, name="aco-traditional", dynamic_factors=False,
                                  improved_heuristic=False)
#: the paper's four compared algorithms, as printed
CONFIGS = {c.name: c for c in (TRADITIONAL, HEURISTIC, HEURISTIC_EVAPORATION, PROPOSED)}
#: reading: theta (Eq.8) at the current node, the angle between the step and the goal direction
PROPOSED_HEADING = dataclasses.replace(PROPOSED, name="aco-proposed-heading", theta_mode="heading")
#: reading: alpha, beta inside the ranges the text calls best (alpha 1.5-2.5, beta 8-10), in its direction
PROPOSED_RANGES = dataclasses.replace(PROPOSED, name="aco-proposed-ranges", schedule="ranges")
#: the strongest colony of the paper's parts plus the ACS / MMAS rules, chosen by benchmarks.study_aco
#: on generated worlds (docs/aco.md has the study)
#: (the selection drops Eq.13's evaporation and Eq.10's local update, keeps Eq.2-9 with the heading theta and
#: the prose direction of the schedules, and adds ACS's q0 and best-so-far deposit and the tube step)
BEST = dataclasses.replace(PROPOSED, name="aco-best", schedule="prose", theta_mode="heading",
                           normal_evaporation=False, local_update=False, q0=0.9, deposit_rule="best-so-far",
                           tube_radius=10)
#: the readings beside them (docs/aco.md)
READINGS = {c.name: c for c in (PROPOSED_HEADING, PROPOSED_RANGES, BEST)}
#: every registered ACO planner's default config, by planner name
PLANNER_CONFIGS = {**CONFIGS, **READINGS}


# ----------------------------------------------------------------------------- pure formulas
def _linear(R, R_max, ends):
    frac = (np.asarray(R, dtype=float) - 1.0) / (R_max - 1.0) if R_max > 1 else 0.0 * np.asarray(R, dtype=float)
    return ends[0] + (ends[1] - ends[0]) * frac


def alpha_schedule(R, R_max, a=3.0, vartheta=1.36, schedule="printed", ends=(1.5, 2.5)):
    """Eq.2: alpha(R) = a / (1 + vartheta exp(R/R_max)); "prose" uses exp(-R/R_max).

    "ranges": linear in R from ends[0] at R = 1 to ends[1] at R = R_max.
    """
    if schedule not in _SCHEDULES:
        raise ValueError(f"schedule must be one of {_SCHEDULES}, got {schedule!r}")
    if schedule == "ranges":
        return _linear(R, R_max, ends)
    s = 1.0 if schedule == "printed" else -1.0
    return a / (1.0 + vartheta * np.exp(s * np.asarray(R, dtype=float) / R_max))


def beta_schedule(R, R_max, b=5.0, vartheta=1.36, schedule="printed", ends=(10.0, 8.0)):
    """Eq.3: beta(R) = b / (1 + vartheta exp(-R/R_max)); "prose" uses exp(+R/R_max).

    "ranges": linear in R from ends[0] at R = 1 to ends[1] at R = R_max.
    """
    if schedule not in _SCHEDULES:
        raise ValueError(f"schedule must be one of {_SCHEDULES}, got {schedule!r}")
    if schedule == "ranges":
        return _linear(R, R_max, ends)
    s = -1.0 if schedule == "printed" else 1.0
    return b / (1.0 + vartheta * np.exp(s * np.asarray(R, dtype=float) / R_max))


def deposit_schedule(rule, R_max):
    """Who deposits in each iteration R = 1..R_max: an int array, 0 all, 1 iteration-best, 2 best-so-far.

    "mmas": Stuetzle and Hoos's schedule from the iteration-best to the best-so-far
    ant, the best-so-far depositing every f-th iteration: f = inf for R/R_max <= 0.1,
    5 up to 0.3, 3 up to 0.5, 2 up to 0.75 and 1 after (their thresholds 25, 75, 125
    of a 250-iteration run; the last quarter is best-so-far only).
    """
    if rule not in _DEPOSIT_RULES:
        raise ValueError(f"rule must be one of {_DEPOSIT_RULES}, got {rule!r}")
    R = np.arange(1, int(R_max) + 1)
    if rule == "all":
        return np.full(len(R), _W_ALL, dtype=np.int64)
    if rule == "iteration-best":
        return np.full(len(R), _W_ITERATION_BEST, dtype=np.int64)
    if rule == "best-so-far":
        return np.full(len(R), _W_BEST_SO_FAR, dtype=np.int64)
    q = R / float(R_max)
    f = np.select([q <= 0.1, q <= 0.3, q <= 0.5, q <= 0.75], [0, 5, 3, 2], 1)
    bs = (f > 0) & (R % np.maximum(f, 1) == 0)
    return np.where(bs, _W_BEST_SO_FAR, _W_ITERATION_BEST).astype(np.int64)


def mmas_bounds(best_len, n_decisions, avg, C=1.0, unit=1.0, p_best=0.05):
    """MMAS's pheromone bounds (tau_min, tau_max) for a best-so-far path of length ``best_len``.

    tau_max = C / (best_len / unit): the fixed point of Eq.11 under the
    best-so-far ant's deposit (Stuetzle and Hoos's 1 / (rho L_bs) for their
    update tau <- (1 - rho) tau + 1/L); tau_min = tau_max (1 - p^(1/n)) /
    ((avg - 1) p^(1/n)) with p = p_best, n the decisions of a path and avg the
    choices per decision (tau_min = 0 when avg <= 1).
    """
    hi = C / (float(best_len) / unit)
    return hi * _tau_min_ratio(n_decisions, avg, p_best), hi


def _tau_min_ratio(n_decisions, avg, p_best):
    if avg <= 1 or n_decisions < 1:
        return 0.0
    pn = p_best ** (1.0 / n_decisions)
    return (1.0 - pn) / ((avg - 1.0) * pn)


def omega_coefficient(g, f, omega0=0.25):
    """Eq.9: omega = omega0 + (1 - omega0) g/f (g/f = 1 when f = 0)."""
    frac = 1.0 if f == 0 else np.asarray(g, dtype=float) / f
    return omega0 + (1.0 - omega0) * frac


def spatial_angle(p_a, p_next, goal, mode="printed"):
    """Eq.8's theta (radians) for the step p_a -> p_next towards ``goal``.

    ``mode="printed"``: Eq.8 as printed, the angle at the goal between
    P_aE = goal - p_a and P_{a+1}E = goal - p_next (0 for a step straight
    towards the goal and for one straight away from it).
    ``mode="heading"``: the angle at p_a between the step p_next - p_a and the
    goal direction goal - p_a (0 straight towards the goal, pi straight away).
    Evaluated as atan2(|u x v|, u . v) (equal to the arccos form, accurate near
    0); 0 when either vector vanishes. Broadcasts over leading axes.
    """
    if mode == "printed":
        u = np.asarray(goal, float) - np.asarray(p_a, float)
        v = np.asarray(goal, float) - np.asarray(p_next, float)
    elif mode == "heading":
        u = np.asarray(goal, float) - np.asarray(p_a, float)
        v = np.asarray(p_next, float) - np.asarray(p_a, float)
    else:
        raise ValueError(f"mode must be 'printed' or 'heading', got {mode!r}")
    u, v = np.broadcast_arrays(u, v)
    cr = np.linalg.norm(np.cross(u, v), axis=-1)
    dot = np.sum(u * v, axis=-1)
    th = np.arctan2(cr, dot)
    zero = (np.linalg.norm(u, axis=-1) == 0) | (np.linalg.norm(v, axis=-1) == 0)
    return np.where(zero, 0.0, th)


def angle_factor(theta, thetas_all, omega, eps=1e-6):
    """Eq.7: chi = omega / (theta + mean(thetas_all) + eps); thetas_all: every feasible candidate's theta."""
    return omega / (np.asarray(theta, dtype=float) + float(np.mean(thetas_all)) + eps)


def heuristic_eta(D, Q, chi=1.0, S=1.0, dist_min=0.5):
    """Eq.4: eta = S (1/D)(1/Q) chi with D, Q in cells, each floored at ``dist_min``."""
    D = np.maximum(np.asarray(D, dtype=float), dist_min)
    Q = np.maximum(np.asarray(Q, dtype=float), dist_min)
    return S * chi / (D * Q)


def normal_rho(x, psi=300.0, sigma=1.0, mu=0.0, rho_min=0.05, rho_max=0.95, clip=True):
    """Eq.13: rho = psi / (sqrt(2 pi) sigma) exp(-(x - mu)^2 / (2 sigma^2)), clipped to [rho_min, rho_max]."""
    x = np.asarray(x, dtype=float)
    r = psi / (math.sqrt(2.0 * math.pi) * sigma) * np.exp(-((x - mu) ** 2) / (2.0 * sigma * sigma))
    return np.clip(r, rho_min, rho_max) if clip else r


def transition_probabilities(tau, eta, alpha, beta):
    """Eq.1 over one candidate set (eta = 0 marks an infeasible candidate, S = 0)."""
    tau = np.asarray(tau, dtype=float)
    eta = np.asarray(eta, dtype=float)
    w = tau ** alpha * eta ** beta
    w = np.where(eta > 0, w, 0.0)
    s = w.sum()
    if s <= 0:
        raise ValueError("no feasible candidate (every eta is 0)")
    return w / s


def local_update(tau, varsigma=0.5, tau0=1.2):
    """Eq.10: tau = (1 - varsigma) tau + varsigma tau0."""
    return (1.0 - varsigma) * np.asarray(tau, dtype=float) + varsigma * tau0


def global_update(tau, rho, dtau):
    """Eq.11: tau = (1 - rho) tau + rho dtau."""
    return (1.0 - np.asarray(rho, dtype=float)) * np.asarray(tau, dtype=float) + rho * np.asarray(dtau, dtype=float)


def deposit(lengths, C=1.0, unit=1.0):
    """Eq.12: dtau = sum_k C / L_k with L_k in units of ``unit`` (the straight start->goal distance)."""
    return float(np.sum(C / (np.asarray(lengths, dtype=float) / unit)))


# ----------------------------------------------------------------------------- kernels
@njit(cache=True)
def _atan2_angle(ux, uy, uz, vx, vy, vz):
    cx = uy * vz - uz * vy
    cy = uz * vx - ux * vz
    cz = ux * vy - uy * vx
    cr = math.sqrt(cx * cx + cy * cy + cz * cz)
    dot = ux * vx + uy * vy + uz * vz
    if (ux == 0.0 and uy == 0.0 and uz == 0.0) or (vx == 0.0 and vy == 0.0 and vz == 0.0):
        return 0.0
    return math.atan2(cr, dot)


@njit(cache=True)
def _fill_node(n, edge_ok, offsets, directions, dir_len, shape, cell, goal, kind, eps, dmin, heading, row, theta_buf):
    """The static part of log(eta) for every direction out of node n (Eq.4-8 without omega).

    ``heading``: theta is the angle at node n between the step and n->goal
    (theta_mode "heading"), else Eq.8 as printed (the angle at the goal).
    """
    ny = shape[1]
    nz = shape[2]
    i = n // (ny * nz)
    j = (n // nz) % ny
    k = n % nz
    cbar = (cell[0] + cell[1] + cell[2]) / 3.0
    ux = goal[0] - i * cell[0]
    uy = goal[1] - j * cell[1]
    uz = goal[2] - k * cell[2]
    nm = edge_ok.shape[1]
    cnt = 0
    tsum = 0.0
    for m in range(nm):
        if not edge_ok[n, m]:
            row[m] = -np.inf
            continue
        vx = goal[0] - (i + directions[m, 0]) * cell[0]
        vy = goal[1] - (j + directions[m, 1]) * cell[1]
        vz = goal[2] - (k + directions[m, 2]) * cell[2]
        D = max(dir_len[m] / cbar, dmin)  # Eq.5, cells
        Q = max(math.sqrt(vx * vx + vy * vy + vz * vz) / cbar, dmin)  # Eq.6, cells
        if kind == 1:
            row[m] = -math.log(D) - math.log(Q)
        elif kind == 2:
            row[m] = -math.log(D)
        elif kind == 3:
            row[m] = -math.log(Q)
        else:
            if heading:  # the angle at node a between a->a+1 and a->E
                th = _atan2_angle(ux, uy, uz, directions[m, 0] * cell[0], directions[m, 1] * cell[1],
                                  directions[m, 2] * cell[2])
            else:  # Eq.8 as printed: the angle at E between P_aE and P_{a+1}E
                th = _atan2_angle(ux, uy, uz, vx, vy, vz)
            theta_buf[m] = th
            tsum += th
            row[m] = -math.log(D) - math.log(Q)
        cnt += 1
    if kind == 0 and cnt > 0:
        # Eq.7 without omega (it cancels in Eq.1), Eq.4: log eta = -log D - log Q - log(theta + mean + eps)
        mean = tsum / cnt
        for m in range(nm):
            if edge_ok[n, m]:
                row[m] -= math.log(theta_buf[m] + mean + eps)


@njit(cache=True)
def _alive_kernel(edge_ok, offsets, goal_nodes):
    """Nodes from which some goal-joined node is reachable (reverse BFS)."""
    n = edge_ok.shape[0]
    nm = edge_ok.shape[1]
    alive = np.zeros(n, dtype=np.bool_)
    queue = np.empty(n, dtype=np.int64)
    tail = 0
    for t in range(goal_nodes.shape[0]):
        g = goal_nodes[t]
        if not alive[g]:
            alive[g] = True
            queue[tail] = g
            tail += 1
    head = 0
    while head < tail:
        v = queue[head]
        head += 1
        for m in range(nm):
            u = v - offsets[m]
            if u < 0 or u >= n or alive[u]:
                continue
            if edge_ok[u, m]:
                alive[u] = True
                queue[tail] = u
                tail += 1
    return alive


@njit(cache=True, inline="always")
def _roulette(cand, w, cnt, mx):
    """Eq.1's draw: candidate c with probability exp(w[c] - mx) / sum (w holds log-weights; overwritten)."""
    tot = 0.0
    for c in range(cnt):
        w[c] = math.exp(w[c] - mx)
        tot += w[c]
    u = np.random.random() * tot
    acc = 0.0
    for c in range(cnt):
        acc += w[c]
        if u < acc:
            return cand[c]
    return cand[cnt - 1]


@njit(cache=True, inline="always")
def _local_update(ltau, node, G, varsigma, tau0, bounds, bset, llo, lo, hi):
    """Eq.10 on ``node``, tau kept as log(tau) - G (with the MMAS bounds when they are on)."""
    if bounds:
        tv = math.exp(max(ltau[node], llo) + G)
        tv = (1.0 - varsigma) * tv + varsigma * tau0
        if bset:
            tv = min(max(tv, lo), hi)
        ltau[node] = math.log(tv) - G
    else:
        tv = math.exp(ltau[node] + G)
        ltau[node] = math.log((1.0 - varsigma) * tv + varsigma * tau0) - G


@njit(cache=True, inline="always")
def _choose(cand, w, cnt, mx, q0):
    """ACS's pseudo-random-proportional rule: with probability q0 the largest weight (first of ties), else Eq.1.

    With q0 = 0 no number is drawn for the exploitation test (the stream of Eq.1 alone).
    """
    if q0 > 0.0 and np.random.random() < q0:
        for c in range(cnt):
            if w[c] == mx:
                return cand[c]
    return _roulette(cand, w, cnt, mx)


@njit(cache=True)
def _colony(edge_ok, offsets, directions, dir_len, shape, cell, start, goal,
            start_nodes, start_cost, start_le, to_goal, slot, table, used, kind, chi_eps, dmin, heading,
            layered, layer_axis, n_layers, max_steps, prune, alive,
            n_ants, n_iter, alphas, betas,
            normal_evap, rho_const, psi, sigma, mu, rho_min, rho_max, win_d, win_x,
            use_local, varsigma, tau0, C, unit, seed,
            q0, who, bounds, lo_ratio, tube_r):
    np.random.seed(seed)
    n = edge_ok.shape[0]
    nm = edge_ok.shape[1]
    ny = shape[1]
    nz = shape[2]
    cbar = (cell[0] + cell[1] + cell[2]) / 3.0
    d0 = math.sqrt((goal[0] - start[0]) ** 2 + (goal[1] - start[1]) ** 2 + (goal[2] - start[2]) ** 2)
    f_layers = n_layers - 1
    # pheromone: tau = exp(ltau + G)
    ltau = np.full(n, math.log(tau0))
    G = 0.0
    max_len = max_steps + 1
    paths = np.empty((n_ants, max_len), dtype=np.int64)
    plen = np.zeros(n_ants, dtype=np.int64)
    alen = np.full(n_ants, np.inf)
    visited = np.zeros(n if not layered else 1, dtype=np.int64)
    theta_buf = np.empty(nm)
    cand = np.empty(max(nm, start_nodes.shape[0]), dtype=np.int64)
    w = np.empty(max(nm, start_nodes.shape[0]))
    dtau = np.zeros(n)
    xdist = np.full(n, np.inf)
    tflag = np.zeros(n, dtype=np.bool_)
    touched = np.empty(n, dtype=np.int64)
    best_nodes = np.empty(max_len, dtype=np.int64)
    best_n = 0
    best_len = np.inf
    h_best = np.empty(n_iter)
    h_itbest = np.empty(n_iter)
    h_mean = np.empty(n_iter)
    h_fin = np.zeros(n_iter, dtype=np.int64)
    h_dead = np.zeros(n_iter, dtype=np.int64)
    dead_at = np.zeros(max_len + 1, dtype=np.int64)  # dead ends by the number of path nodes
    steps_total = 0
    stamp = 0
    rho_default = rho_min if normal_evap else rho_const
    lg_default = math.log1p(-rho_default)
    peak = psi / (math.sqrt(2.0 * math.pi) * sigma)
    # MMAS bounds: set once an ant has finished; the lower one is applied on reading (see run_aco)
    bset = np.bool_(False)  # (not a literal: one compiled _local_update)
    lo = 0.0
    hi = np.inf
    tube = tube_r > 0 and layered
    tw = 2 * tube_r + 1
    t_cost = np.empty((max_len if tube else 1, tw * tw))
    t_pred = np.empty((max_len if tube else 1, tw * tw), dtype=np.int64)
    t_out = np.empty(max_len, dtype=np.int64)
    t_last_in = np.full(max_len, -1, dtype=np.int64)  # the last DP's input and result: a repeat costs no DP
    t_last_n = 0
    t_last_len = np.inf
    h_tube = np.zeros(n_iter)
    for it in range(n_iter):
        alpha = alphas[it]
        beta = betas[it]
        llo = math.log(lo) - G if bset and lo > 0.0 else -np.inf  # log(tau_min) - G: the stored floor
        it_best = -1
        it_best_len = np.inf
        sum_len = 0.0
        for a in range(n_ants):
            stamp += 1
            # --- the start step: choose among the nodes joined to the start
            cnt = np.int64(0)  # (not the literal 0: one compiled _choose, see astar's heap)
            mx = -np.inf
            for t in range(start_nodes.shape[0]):
                s = start_nodes[t]
                if prune and not alive[s]:
                    continue
                lt = ltau[s]
                if bounds and lt < llo:
                    lt = llo
                lw = alpha * lt + beta * start_le[t]
                cand[cnt] = t
                w[cnt] = lw
                if lw > mx:
                    mx = lw
                cnt += 1
            if cnt == 0:
                plen[a] = 0
                alen[a] = np.inf
                h_dead[it] += 1
                dead_at[0] += 1
                continue
            pick = _choose(cand, w, cnt, mx, q0)
            cur = start_nodes[pick]
            length = start_cost[pick]
            paths[a, 0] = cur
            np_ = 1
            steps_total += 1
            if use_local:  # Eq.10
                _local_update(ltau, cur, G, varsigma, tau0, bounds, bset, llo, lo, hi)
            if not layered:
                visited[cur] = stamp
            finished = False
            while True:
                if to_goal[cur] < np.inf:
                    length += to_goal[cur]
                    finished = True
                    break
                if np_ > max_steps or (layered and np_ >= max_steps):
                    # (layered: on the last plane and not joined to the goal: a dead end; the
                    # graph may hold edges beyond the goal's plane for other queries)
                    break
                if slot[cur] < 0:
                    # first visit of this node by any ant of any run on the graph:
                    # give it a row of the compact cache (grown by doubling)
                    if used[0] == table.shape[0]:
                        grown = np.empty((2 * table.shape[0], nm))
                        # (element loops, not a slice copy: numba's slice assignment compiles a
                        # shape-mismatch message formatter, some 2.5 s of a cold first call)
                        for r in range(used[0]):
                            for c in range(nm):
                                grown[r, c] = table[r, c]
                        table = grown
                    slot[cur] = used[0]
                    used[0] += 1
                    _fill_node(cur, edge_ok, offsets, directions, dir_len, shape, cell, goal, kind,
                               chi_eps, dmin, heading, table[slot[cur]], theta_buf)
                row = slot[cur]
                cnt = np.int64(0)
                mx = -np.inf
                for m in range(nm):
                    if not edge_ok[cur, m]:
                        continue
                    v = cur + offsets[m]
                    if prune and not alive[v]:
                        continue
                    if not layered and visited[v] == stamp:
                        continue
                    lt = ltau[v]
                    if bounds and lt < llo:
                        lt = llo
                    lw = alpha * lt + beta * table[row, m]  # Eq.1 numerator, in logs
                    cand[cnt] = m
                    w[cnt] = lw
                    if lw > mx:
                        mx = lw
                    cnt += 1
                if cnt == 0:
                    break
                pick = _choose(cand, w, cnt, mx, q0)
                v = cur + offsets[pick]
                length += dir_len[pick]
                paths[a, np_] = v
                np_ += 1
                steps_total += 1
                if use_local:  # Eq.10
                    _local_update(ltau, v, G, varsigma, tau0, bounds, bset, llo, lo, hi)
                if not layered:
                    visited[v] = stamp
                cur = v
            plen[a] = np_
            if finished:
                alen[a] = length
                h_fin[it] += 1
                sum_len += length
                if length < it_best_len:
                    it_best_len = length
                    it_best = a
            else:
                alen[a] = np.inf
                h_dead[it] += 1
                dead_at[np_] += 1
        # --- the tube step: the iteration's best ant takes the shortest path within +-tube_r cells of its own
        if tube and it_best >= 0:
            pn = plen[it_best]
            same = pn == t_last_n
            if same:
                for t in range(pn):
                    if paths[it_best, t] != t_last_in[t]:
                        same = False
                        break
            if same:
                tl = t_last_len
                tn = pn
            else:
                for t in range(pn):
                    t_last_in[t] = paths[it_best, t]
                t_last_n = pn
                tl, tn = _tube_dp(paths[it_best], pn, tube_r, edge_ok, offsets, dir_len, shape, layer_axis,
                                  start_nodes, start_cost, to_goal, t_cost, t_pred, t_out)
                t_last_len = tl
            if tl < it_best_len:
                h_tube[it] = it_best_len - tl
                sum_len += tl - it_best_len
                for t in range(tn):
                    paths[it_best, t] = t_out[t]
                alen[it_best] = tl
                it_best_len = tl
        # --- bookkeeping
        improved = False
        if it_best >= 0 and it_best_len < best_len:
            best_len = it_best_len
            best_n = plen[it_best]
            for t in range(best_n):
                best_nodes[t] = paths[it_best, t]
            improved = True
        h_best[it] = best_len
        h_itbest[it] = it_best_len
        h_mean[it] = sum_len / h_fin[it] if h_fin[it] > 0 else np.inf
        # --- MMAS bounds from the best so far (tau_max = C / L_bs never decreases, nor tau_min)
        first_set = False
        if bounds and improved:
            hi = C / (best_len / unit)
            lo = hi * lo_ratio
            first_set = not bset
            bset = True
        # --- global update (Eq.11-13) on the touched nodes; G evaporates the rest
        nt = 0
        wk = who[it]
        if wk == 0:
            for a in range(n_ants):
                if alen[a] < np.inf:
                    inc = C / (alen[a] / unit)  # Eq.12, L_k in straight start-goal lengths
                    for t in range(plen[a]):
                        v = paths[a, t]
                        dtau[v] += inc
                        if not tflag[v]:
                            tflag[v] = True
                            touched[nt] = v
                            nt += 1
        elif wk == 1:
            if it_best >= 0:
                inc = C / (it_best_len / unit)
                for t in range(plen[it_best]):
                    v = paths[it_best, t]
                    dtau[v] += inc
                    if not tflag[v]:
                        tflag[v] = True
                        touched[nt] = v
                        nt += 1
        else:
            if best_len < np.inf:
                inc = C / (best_len / unit)
                for t in range(best_n):
                    v = best_nodes[t]
                    dtau[v] += inc
                    if not tflag[v]:
                        tflag[v] = True
                        touched[nt] = v
                        nt += 1
        if normal_evap and it_best >= 0:
            for t in range(plen[it_best]):
                p = paths[it_best, t]
                pi = p // (ny * nz)
                pj = (p // nz) % ny
                pk = p % nz
                for o in range(win_x.shape[0]):
                    qi = pi + win_d[o, 0]
                    qj = pj + win_d[o, 1]
                    qk = pk + win_d[o, 2]
                    if qi < 0 or qi >= shape[0] or qj < 0 or qj >= ny or qk < 0 or qk >= nz:
                        continue
                    q = (qi * ny + qj) * nz + qk
                    x = win_x[o]
                    if x < xdist[q]:
                        xdist[q] = x
                    if not tflag[q]:
                        tflag[q] = True
                        touched[nt] = q
                        nt += 1
        G_new = G + lg_default
        for t in range(nt):
            v = touched[t]
            if normal_evap:
                x = xdist[v]
                if x < np.inf:
                    r = peak * math.exp(-((x - mu) ** 2) / (2.0 * sigma * sigma))  # Eq.13
                    r = min(max(r, rho_min), rho_max)
                else:
                    r = rho_min
            else:
                r = rho_const
            if bounds:
                tv = math.exp(max(ltau[v], llo) + G)
                tv = (1.0 - r) * tv + r * dtau[v]  # Eq.11
                if bset:
                    tv = min(max(tv, lo), hi)
            else:
                tv = math.exp(ltau[v] + G)
                tv = (1.0 - r) * tv + r * dtau[v]  # Eq.11
            ltau[v] = math.log(tv) - G_new
            dtau[v] = 0.0
            xdist[v] = np.inf
            tflag[v] = False
        G = G_new
        if first_set:  # the first bounds also cap every node still above tau_max (tau0 = 1.2 > C / L)
            lhi = math.log(hi) - G
            for v in range(n):
                if ltau[v] > lhi:
                    ltau[v] = lhi
    return (best_nodes[:best_n].copy(), best_len, h_best, h_itbest, h_mean, h_fin, h_dead, steps_total, dead_at,
            table, h_tube, ltau, G, lo if bset else 0.0)


# ----------------------------------------------------------------------------- caches
_ETA_CACHE: dict = {}
_ALIVE_CACHE: dict = {}
#: graphs (and heuristic kinds) whose caches are kept; the oldest goes first
_CACHE_SIZE = 8


def _kind_of(cfg: ACOConfig) -> int:
    if cfg.improved_heuristic:
        return _K_IMPROVED
    return {"DQ": _K_DQ, "D": _K_D, "Q": _K_Q}[cfg.traditional_heuristic]


def theta_mode_for(config: ACOConfig, graph_kind: str) -> str:
    """The theta reading a config uses on a graph kind: "printed" or "heading" ("auto" resolved)."""
    if config.theta_mode != "auto":
        return config.theta_mode
    return "heading" if graph_kind == "grid26" else "printed"


def _eta_cache(graph, kind: int, eps: float, dmin: float, heading: bool) -> list:
    """The lazily filled static log(eta) cache of a graph: [slot (N,) int64, table (K, M), used (1,)].

    Only nodes an ant has stood on get a row (``slot[n]`` >= 0), so memory
    follows the colony's reach, not the grid's size. The kernel grows the
    table and hands it back; ``run_aco`` stores it here.
    """
    improved = kind == _K_IMPROVED
    key = (id(graph), kind, float(eps) if improved else 0.0, float(dmin), bool(heading) and improved)
    ent = _ETA_CACHE.get(key)
    if ent is None or ent[0] is not graph:
        if len(_ETA_CACHE) >= _CACHE_SIZE:
            _ETA_CACHE.pop(next(iter(_ETA_CACHE)))
        m = graph.edge_ok.shape[1]
        ent = [graph, np.full(graph.n_nodes, -1, dtype=np.int64), np.empty((min(graph.n_nodes, 4096), m)),
               np.zeros(1, dtype=np.int64)]
        _ETA_CACHE[key] = ent
    return ent


def _alive(graph) -> np.ndarray:
    ent = _ALIVE_CACHE.get(id(graph))
    if ent is None or ent[0] is not graph:
        if len(_ALIVE_CACHE) >= _CACHE_SIZE:
            _ALIVE_CACHE.pop(next(iter(_ALIVE_CACHE)))
        ent = (graph, _alive_kernel(graph.edge_ok, graph.offsets.astype(np.int64), graph.goal_nodes.astype(np.int64)))
        _ALIVE_CACHE[id(graph)] = ent
    return ent[1]


def _arrays(graph):
    return dict(
        directions=np.ascontiguousarray(graph.directions, dtype=np.int64),
        offsets=np.ascontiguousarray(graph.offsets, dtype=np.int64),
        dir_len=np.ascontiguousarray(graph.dir_len_m, dtype=np.float64),
        shape=np.asarray(graph.grid.shape, dtype=np.int64),
        cell=np.asarray(graph.grid.cell_m, dtype=np.float64),
        goal=np.asarray(graph.goal, dtype=np.float64),
    )


def node_log_eta(graph, node: int, config: ACOConfig = PROPOSED) -> np.ndarray:
    """The kernel's static log(eta) (omega excluded) for every direction out of ``node``.

    -inf where edge_ok is false. For tests and tools: this is exactly what the
    kernel uses, so it can be checked against the pure formulas.
    """
    ar = _arrays(graph)
    row = np.empty(graph.edge_ok.shape[1])
    buf = np.empty(graph.edge_ok.shape[1])
    _fill_node(int(node), graph.edge_ok, ar["offsets"], ar["directions"], ar["dir_len"], ar["shape"], ar["cell"],
               ar["goal"], _kind_of(config), float(config.chi_eps), float(config.dist_min_cells),
               theta_mode_for(config, graph.kind) == "heading", row, buf)
    return row


def _start_log_eta(graph, cfg: ACOConfig) -> np.ndarray:
    """Static log(eta) of the start step (the start point -> each start node)."""
    grid = graph.grid
    cbar = float(np.mean(grid.cell_m))
    pos = grid.positions(graph.start_nodes)
    D = np.maximum(graph.start_cost_m / cbar, cfg.dist_min_cells)
    Q = np.maximum(np.linalg.norm(graph.goal - pos, axis=1) / cbar, cfg.dist_min_cells)
    kind = _kind_of(cfg)
    if kind == _K_D:
        return -np.log(D)
    if kind == _K_Q:
        return -np.log(Q)
    le = -np.log(D) - np.log(Q)
    if kind == _K_IMPROVED and len(pos):
        th = spatial_angle(graph.start, pos, graph.goal, mode=theta_mode_for(cfg, graph.kind))
        le = le - np.log(th + th.mean() + cfg.chi_eps)
    return le


def _evaporation_window(graph, cfg: ACOConfig):
    """Offsets (cells) around a path node whose distance x can give Eq.13 a rho above rho_min.

    rho_raw(x) >= rho_min iff |x - mu| <= s = sigma sqrt(2 ln(peak / rho_min)), so
    only x <= mu + s matters; every other node keeps the default rho_min. On the
    layered graph the offsets lie in the node's plane, on the 26-grid in a cube.
    Returns (W, 3) int64 offsets and (W,) distances in cells (metres / mean cell edge).
    """
    empty = (np.zeros((0, 3), dtype=np.int64), np.zeros(0))
    if not cfg.normal_evaporation:
        return empty
    peak = cfg.psi / (math.sqrt(2 * math.pi) * cfg.sigma)
    if peak <= cfg.rho_min:
        return empty
    x_hi = cfg.mu + cfg.sigma * math.sqrt(2.0 * math.log(peak / cfg.rho_min))
    if x_hi < 0:
        return empty
    cell = np.asarray(graph.grid.cell_m, dtype=float)
    cbar = float(cell.mean())
    r = np.floor(x_hi * cbar / cell + 1e-9).astype(int)
    r = np.minimum(r, np.array(graph.grid.shape) - 1)
    if graph.kind == "layered":
        r[graph.axis] = 0
    axes = [np.arange(-r[i], r[i] + 1) for i in range(3)]
    d = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    x = np.linalg.norm(d * cell, axis=1) / cbar
    keep = x <= x_hi
    return np.ascontiguousarray(d[keep], dtype=np.int64), np.ascontiguousarray(x[keep])


# ----------------------------------------------------------------------------- driver
def _n_decisions(graph) -> int:
    """Decisions on a path, n of MMAS's tau_min rule: one per plane on the layered graph, the Chebyshev
    distance + 1 (the fewest on any path) on the 26-grid."""
    if graph.kind == "layered":
        return int(graph.n_layers)
    return int(np.max(np.abs(graph.grid.nearest_index(graph.goal) - graph.grid.nearest_index(graph.start)))) + 1


def run_aco(graph, config: ACOConfig = PROPOSED, seed=None, *, pheromone: bool = False) -> dict:
    """Run the colony on a SearchGraph (no direct-segment shortcut).

    Returns a dict: ``nodes`` (the best ant's grid nodes, start node first),
    ``length_m`` (inf if no ant finished), per-iteration arrays
    ``best_so_far``, ``iteration_best``, ``mean``, ``finished``, ``dead_ends``,
    and ``ant_steps``, ``kernel_s`` (wall) and ``kernel_cpu_s`` (CPU), ``kernel_seed``, ``max_steps``,
    ``dead_at`` (dead ends counted by the number of nodes the ant had visited),
    ``theta_mode`` (the reading used, "auto" resolved), ``tube_applied`` and
    ``tube_gain`` (per iteration, metres the tube step took off the iteration's best).
    ``pheromone=True`` adds ``tau``: every node's pheromone after the last iteration.
    """
    cfg = config
    cfg.validate()
    if graph.kind == "layered":
        layered = True
        max_steps = int(graph.n_layers)  # start node + (n_layers - 1) moves
    else:
        layered = False
        cheb = int(np.max(np.abs(graph.grid.nearest_index(graph.goal) - graph.grid.nearest_index(graph.start))))
        max_steps = int(cfg.max_steps) if cfg.max_steps is not None else 4 * cheb + 20
    # the colony's tables: every ant's path (int64, n_ants x (max_steps + 1)) and its bookkeeping; refused
    # before the allocation (an outside sweep: n_ants = 10**9 ended in numba's MemoryError)
    need = 8.0 * cfg.n_ants * (max_steps + 1) * 2 + 16.0 * cfg.n_iterations
    if need > MAX_COLONY_BYTES:
        raise ValueError(f"ACOConfig: {cfg.n_ants} ants x {max_steps} steps x {cfg.n_iterations} iterations need "
                         f"about {need / 2**30:.3g} GiB of tables, more than the limit of "
                         f"{MAX_COLONY_BYTES / 2**30:g} GiB: fewer ants (n_ants) or steps (max_steps)")
    rng = np.random.default_rng(seed)
    kseed = int(rng.integers(0, 2**31 - 1))
    R = np.arange(1, cfg.n_iterations + 1, dtype=float)
    if cfg.dynamic_factors:
        alphas = alpha_schedule(R, cfg.n_iterations, cfg.a, cfg.vartheta, cfg.schedule, cfg.alpha_range)
        betas = beta_schedule(R, cfg.n_iterations, cfg.b, cfg.vartheta, cfg.schedule, cfg.beta_range)
    else:
        alphas = np.full(cfg.n_iterations, float(cfg.alpha))
        betas = np.full(cfg.n_iterations, float(cfg.beta))
    kind = _kind_of(cfg)
    heading = theta_mode_for(cfg, graph.kind) == "heading"
    cache = _eta_cache(graph, kind, cfg.chi_eps, cfg.dist_min_cells, heading)
    start_le = _start_log_eta(graph, cfg).astype(np.float64)
    to_goal = np.full(graph.n_nodes, np.inf)
    # several links to one node cannot happen (windows are sets), but keep the shortest
    np.minimum.at(to_goal, graph.goal_nodes, graph.goal_cost_m)
    alive = _alive(graph) if cfg.prune_dead_ends else np.ones(1, dtype=np.bool_)
    unit = float(np.linalg.norm(graph.goal - graph.start)) or 1.0
    ar = _arrays(graph)
    win_d, win_x = _evaporation_window(graph, cfg)
    who = deposit_schedule(cfg.deposit_rule, cfg.n_iterations)
    if cfg.tube_radius > 0 and layered:
        check_layout(graph)
    lo_ratio = _tau_min_ratio(_n_decisions(graph), graph.edge_ok.shape[1], cfg.p_best) if cfg.tau_bounds else 0.0
    t = time.perf_counter()
    c = time.process_time()
    out = _colony(graph.edge_ok, ar["offsets"], ar["directions"], ar["dir_len"], ar["shape"], ar["cell"],
                  np.asarray(graph.start, dtype=np.float64), ar["goal"],
                  np.ascontiguousarray(graph.start_nodes, dtype=np.int64),
                  np.ascontiguousarray(graph.start_cost_m, dtype=np.float64), start_le, to_goal,
                  cache[1], cache[2], cache[3],
                  kind, float(cfg.chi_eps), float(cfg.dist_min_cells), heading,
                  layered, int(graph.axis), int(graph.n_layers), max_steps, bool(cfg.prune_dead_ends), alive,
                  int(cfg.n_ants), int(cfg.n_iterations), alphas, betas,
                  bool(cfg.normal_evaporation), float(cfg.rho_constant), float(cfg.psi), float(cfg.sigma),
                  float(cfg.mu), float(cfg.rho_min), float(cfg.rho_max), win_d, win_x,
                  bool(cfg.local_update), float(cfg.varsigma), float(cfg.tau0), float(cfg.C), unit, kseed,
                  float(cfg.q0), who, bool(cfg.tau_bounds), float(lo_ratio),
                  # (a radius past the grid's extent is the whole plane: the same tube, no huge table)
                  int(min(cfg.tube_radius, max(graph.grid.shape))))
    kernel_s = time.perf_counter() - t
    kernel_cpu_s = time.process_time() - c
    nodes, best, h_best, h_it, h_mean, h_fin, h_dead, steps, dead_at, cache[2], h_tube, ltau, G, lo = out
    extra = {"tau": np.maximum(np.exp(ltau + G), lo)} if pheromone else {}
    return dict(**extra, nodes=nodes, length_m=float(best), best_so_far=h_best, iteration_best=h_it, mean=h_mean,
                finished=h_fin, dead_ends=h_dead, ant_steps=int(steps), kernel_s=kernel_s,
                kernel_cpu_s=kernel_cpu_s, kernel_seed=kseed,
                max_steps=max_steps, dead_at=dead_at, theta_mode="heading" if heading else "printed",
                tube_gain=h_tube, tube_applied=bool(cfg.tube_radius > 0 and layered))


def _optimal_iteration(best_so_far: np.ndarray) -> int | None:
    final = best_so_far[-1]
    if not np.isfinite(final):
        return None
    return int(np.flatnonzero(best_so_far == final)[0]) + 1


def _plan_aco(planner: str, scenario, seed=None, graphs=None, config: ACOConfig | None = None,
              graph: str = "layered", k: int = 2) -> PlanResult:
    cfg = PLANNER_CONFIGS[planner] if config is None else config
    if not isinstance(cfg, ACOConfig):
        raise TypeError(f"config must be an ACOConfig, got {type(cfg).__name__}")
    cfg.validate()
    if graph not in ("layered", "grid26"):
        raise ValueError(f"graph must be 'layered' or 'grid26', got {graph!r}")
    if graphs is None:
        from .world import Problem, world_for

        graphs = Problem(world_for(scenario), scenario)
    t = time.perf_counter()
    g = graphs.get(graph, k=k)
    graph_time = time.perf_counter() - t
    t0 = time.perf_counter()
    base_info = {"config": cfg.name, "graph": g.kind, "k": int(g.k_window), "ants": cfg.n_ants,
                 "theta_mode": theta_mode_for(cfg, g.kind)}
    if g.direct_ok:
        path = np.vstack([g.start, g.goal])
        return PlanResult(path, float(np.linalg.norm(g.goal - g.start)), "success",
                          "the straight segment start->goal is free (the trivial optimum; no colony run)", planner,
                          iterations=None, time_s=time.perf_counter() - t0, graph_time_s=graph_time, seed=seed,
                          info={**base_info, "iterations_run": 0, "ant_steps": 0, "ant_steps_per_s": 0.0})
    if len(g.start_nodes) == 0:
        return _no_path(planner, no_link_message(g, "start"),
                        graph_time_s=graph_time, seed=seed, info=base_info)
    if len(g.goal_nodes) == 0:
        return _no_path(planner, no_link_message(g, "goal"),
                        graph_time_s=graph_time, seed=seed, info=base_info)
    r = run_aco(g, cfg, seed)
    dt = time.perf_counter() - t0
    history = tuple(
        {"iteration": i + 1, "best_so_far_m": float(r["best_so_far"][i]),
         "iteration_best_m": float(r["iteration_best"][i]),
         "mean_m": float(r["mean"][i]), "finished": int(r["finished"][i]), "dead_ends": int(r["dead_ends"][i])}
        for i in range(cfg.n_iterations))
    info = {**base_info, "iterations_run": cfg.n_iterations, "ant_steps": r["ant_steps"],
            "ant_steps_per_s": r["ant_steps"] / r["kernel_s"] if r["kernel_s"] > 0 else float("inf"),
            "kernel_s": r["kernel_s"], "kernel_seed": r["kernel_seed"], "finished_total": int(r["finished"].sum()),
            "dead_ends_total": int(r["dead_ends"].sum()), "max_steps": r["max_steps"],
            "tube_applied": r["tube_applied"], "tube_improved": int(np.count_nonzero(r["tube_gain"])),
            "tube_gain_m": float(r["tube_gain"].sum()), "config_fields": dataclasses.asdict(cfg)}
    if not np.isfinite(r["length_m"]):
        return _no_path(planner, f"no ant reached the goal on the {g.kind} graph in {cfg.n_iterations} iterations "
                                 f"x {cfg.n_ants} ants ({info['dead_ends_total']} dead ends)",
                        history=history, time_s=dt, graph_time_s=graph_time, seed=seed, info=info)
    path = g.path_from_nodes(r["nodes"])
    it = _optimal_iteration(r["best_so_far"])
    return PlanResult(path, r["length_m"], "success",
                      f"best of {cfg.n_ants} ants x {cfg.n_iterations} iterations on the {g.kind} graph "
                      f"(first found at iteration {it})", planner, iterations=it, history=history, time_s=dt,
                      graph_time_s=graph_time, seed=seed, info=info)


def _make_planner(name: str, description: str):
    def planner(problem, seed=None, config: ACOConfig | None = None, graph: str = "layered", k: int = 2) -> PlanResult:
        return _plan_aco(name, problem.scenario, seed=seed, graphs=problem, config=config, graph=graph, k=k)

    planner.__name__ = "_" + name.replace("-", "_")
    planner.__doc__ = description
    faithful = {"aco-traditional": "Traditional Ant Colony", "aco-heuristic": "Heuristic-Only Improved",
                "aco-heuristic-evaporation": "Heuristic and Evaporation Improved", "aco-proposed": "Proposed Method"}
    return register_planner(name, description, deterministic=False, graph="layered", options=ACOConfig,
                            family="aco", paper_name=faithful.get(name),
                            # aco-best joins the benchmark's rows and its seeding table; the other readings on demand
                            benchmark="default" if name in faithful or name == "aco-best" else "optional")(planner)


_aco_traditional = _make_planner("aco-traditional", "Traditional ACO: fixed alpha, beta, eta = 1/(D Q), constant rho")
_aco_heuristic = _make_planner("aco-heuristic", "ACO + dynamic alpha(R), beta(R) and the angle heuristic (Eq.2-9)")
_aco_heuristic_evaporation = _make_planner(
    "aco-heuristic-evaporation", "ACO + dynamic factors, angle heuristic and normal-distribution evaporation (Eq.13)")
_aco_proposed = _make_planner("aco-proposed", "The paper's improved ACO: all of the above + local pheromone update")
_aco_proposed_heading = _make_planner(
    "aco-proposed-heading", "aco-proposed with theta (Eq.8) read at the current node: the step vs the goal direction")
_aco_proposed_ranges = _make_planner(
    "aco-proposed-ranges", "aco-proposed with alpha 1.5 -> 2.5, beta 10 -> 8: the ranges the paper calls best")
_aco_best = _make_planner(
    "aco-best", "The strongest colony of the paper's parts plus ACS/MMAS rules (benchmarks.study_aco chose it)")
