"""Sequential convex refinement (in the spirit of TrajOpt, Schulman et al.).

Decision variables (kilometres internally: the same QPs solve several times
faster than in metres)
    the interior waypoints ``C_1..C_{m-1}``, control points of the flown
    uniform cubic B-spline (see :mod:`trajopt.spline`); ``C_0`` and ``C_m``
    are the start and goal, constants, so the endpoints are exact. Plus one
    slack per clearance point and per curvature point. Each QP is posed in
    *step* variables around the current iterate (small numbers, gradients as
    linear terms).

Cost (convex quadratic)
    ``w_s * sum |C_{i-1} - 2 C_i + C_{i+1}|^2 + w_l * sum |C_{i+1} - C_i|^2 +
    mu * sum(slack) + (w_p / 2) |step|^2``: smoothness (the second
    differences are the curve's r'' at the knots), a length proxy (it also
    spreads the waypoints evenly, which the uniform parameter wants), an L1
    penalty that keeps every QP feasible, and a small proximal term.

Clearance, linearised at the current iterate
    at ``points_per_segment`` points per segment *of the flown curve* (exact
    sparse linear maps of four waypoints each, not points of the polyline),
    with signed distance ``d0``, normal ``n`` and position ``q0``:
    ``n . (q - q0) + d0 >= clearance + margin - slack``. Buried points use
    the height-test normal (see :mod:`trajopt.distance`). The margin tapers to
    zero at the start and goal, whose clearance may be exactly clearance_m.

Curvature, linearised
    ``kappa = |a_n| / |r'|^2`` with ``a_n`` the part of ``r''`` normal to the
    tangent. With the tangent ``tau`` of the current iterate frozen, ``a_n``
    is linear; ``|r'|^2 >= 2 r0' . r' - |r0'|^2`` (a convex function is above
    its tangent plane), so

        |a_n| <= (2 r0' . r' - |r0'|^2) / R_eff

    is a conservative linear *inner* approximation of ``kappa <= 1/R_eff``
    for fixed ``tau``, ``R_eff = min_turn_radius * (1 + curvature_margin)``.
    At a knot this is the brief's ``|C_{i-1} - 2 C_i + C_{i+1}| <= L^2 / R``
    (``L = |r'|``, the local waypoint spacing) restricted to the normal part
    and with ``L^2`` linearised instead of frozen. The disc ``|a_n| <= rho``
    in the plane normal to ``tau`` is replaced by the regular octagon
    inscribed in it (8 linear rows, aligned with the current ``a_n``; at most
    8 % conservative) rather than a box on each component (up to 42 %).
    Imposed at the knots and segment midpoints. The frozen tangent is the
    only approximation that is not conservative; the trust region keeps it
    small and the final check catches the rest. Points whose curvature is far
    below the limit (``curvature_screen``) get no rows in that QP; the merit
    still counts their true violation, so a step that breaks one is rejected
    or repaired at the next linearisation.

Trust region and merit
    A Levenberg-Marquardt style trust region: the proximal term
    ``(w / 2) |step|^2`` in every QP, plus a hard box of ``max_step_m`` on
    each waypoint coordinate (intersected with the world box). A step is
    accepted when the actual decrease of the merit ``cost + mu * (sum of true
    clearance violations + sum of true curvature violations + distance
    outside the world box)`` is at least ``accept_ratio`` times the decrease
    the QP model predicted; ``w`` shrinks after very good steps and grows
    after poor or rejected ones. When the model predicts no more progress
    and violations remain, ``mu`` grows x10 (continuation) up to
    ``penalty_max``. (A box trust region was tried first: with many active
    bounds OSQP needed thousands of iterations per QP.)

Boundary velocities (``refine(..., start_velocity_mps=, end_velocity_mps=)``)
    The curve's tangent at the start is ``r'(0) = C_1 - C_0`` (the phantom
    point makes it so), at the goal ``C_m - C_{m-1}``. A start velocity with
    direction ``w`` pins ``C_1`` to the ray ``C_0 + lambda w``,
    ``lambda >= lambda_min`` (a quarter of the mean waypoint spacing, less
    where the world box is nearer): in every QP two hard rows keep the step
    of ``C_1`` along ``w`` and one bounds ``lambda`` from below, and after
    each step ``C_1`` is projected onto the ray exactly (so OSQP's tolerance
    never tilts the tangent); the initial ``C_1`` is the seed's, projected.
    The same for ``C_{m-1}`` and an end velocity. The curvature at both ends
    stays zero (the phantom points): the curve leaves the start straight
    along ``w``. Without boundary velocities none of this is built, and the
    result is bit-identical to the at-rest formulation.

QPs
    Only rows violated at the current iterate get a slack; the others are
    hard (the zero step satisfies them, so every QP stays feasible). This,
    no Ruiz scaling (the rows are unit normals in km, already well scaled)
    and the proximal term cut OSQP's iterations 10-100x on these problems;
    the QP's clearance rows ask ``qp_buffer_m`` more than the merit so that
    OSQP's 1 m primal tolerance never shows up as a violation. Every QP is
    solved by Drake's OsqpSolver (OSQP 1.0 option names); the program is
    built once and its coefficients, bounds and penalty are updated in place
    each iteration. OSQP "solved" and "solved inaccurate" are exact; at its
    iteration limit the last iterate is still a candidate step (the merit
    decides; it never declares convergence). Other failures (or a non-finite
    solution) are retried with ClarabelSolver; failures become statuses,
    never exceptions.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.sparse as sp

from acoplan.metrics import clean_seed  # (re-exported: the seed's anchoring is the core's)

from .distance import make_distance
from .limits import Limits, RefineOptions
from .result import OptimizerOutcome
from .spline import basis_matrix, dense_samples

__all__ = ["scp_optimize", "resample_seed", "clean_seed", "SCPOutcome"]

_COS8 = math.cos(math.pi / 8.0)
_OCT = np.array([[math.cos(2 * math.pi * j / 8), math.sin(2 * math.pi * j / 8)] for j in range(8)])

# OSQP 1.0 status values (osqp_status_type)
_OSQP_SOLVED, _OSQP_SOLVED_INACCURATE, _OSQP_MAX_ITER = 1, 2, 7


#: kept for compatibility: the SCP's outcome is the backends' common :class:`OptimizerOutcome`
SCPOutcome = OptimizerOutcome


def resample_polyline_n(scenario, p, n: int) -> np.ndarray:
    """``n`` points of the polyline ``p`` evenly spaced in arc length, exact endpoints, inside the world."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    u = np.linspace(0.0, s[-1], n)
    out = np.column_stack([np.interp(u, s, p[:, a]) for a in range(3)])
    out[0], out[-1] = scenario.start, scenario.goal
    return np.clip(out, 0.0, scenario.size)


def resample_seed(scenario, seed, options: RefineOptions) -> np.ndarray:
    """The seed polyline as n waypoints evenly spaced in arc length (metres), exact endpoints."""
    p = clean_seed(scenario, seed)
    L = np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))[-1]
    if options.n_waypoints is not None:
        n = int(options.n_waypoints)
    else:
        n = int(np.clip(math.ceil(L / options.waypoint_spacing_m) + 1, options.min_waypoints,
                        options.max_waypoints))
    return resample_polyline_n(scenario, p, n)


def _ray_room(origin, w, size) -> float:
    """How far the ray origin + lambda w (|w| = 1) stays inside the box [0, size]."""
    room = np.inf
    for a in range(3):
        if w[a] > 1e-15:
            room = min(room, (size[a] - origin[a]) / w[a])
        elif w[a] < -1e-15:
            room = min(room, -origin[a] / w[a])
    return max(float(room), 0.0)


class _Ray:
    """Waypoint ``node`` pinned to ``anchor + lam * w``, ``lam >= lam_min`` (km; see the module docstring)."""

    def __init__(self, node, anchor, w, lam_min):
        self.node = node
        self.anchor = np.asarray(anchor, dtype=float)
        self.w = np.asarray(w, dtype=float)
        self.lam_min = float(lam_min)
        ref = np.array([0.0, 0.0, 1.0]) if abs(self.w[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        e1 = ref - (ref @ self.w) * self.w
        self.e1 = e1 / np.linalg.norm(e1)
        self.e2 = np.cross(self.w, self.e1)

    def project(self, c):
        lam = max(float((c - self.anchor) @ self.w), self.lam_min)
        return self.anchor + lam * self.w


def _boundary_rays(C0_m, size_m, v_start, v_end):
    """Rays for the waypoints next to the ends (km), and C0 with those waypoints projected (metres)."""
    n = len(C0_m)
    L0 = float(np.linalg.norm(np.diff(C0_m, axis=0), axis=1).sum()) / (n - 1)
    rays = []
    C0 = C0_m.copy()
    for v, node, anchor_i, sign in ((v_start, 1, 0, 1.0), (v_end, n - 2, n - 1, -1.0)):
        if v is None:
            continue
        w = sign * np.asarray(v, dtype=float) / np.linalg.norm(v)
        anchor = C0_m[anchor_i]
        room = _ray_room(anchor, w, size_m)
        lam_min = min(0.25 * L0, 0.5 * room)
        lam = float(np.clip((C0[node] - anchor) @ w, lam_min, max(lam_min, room)))
        C0[node] = anchor + lam * w
        rays.append(_Ray(node, anchor / 1000.0, w, lam_min / 1000.0))
    return rays, C0


class _PointSet:
    """Points (segment, t) of the curve: sparse basis matrices for r, r', r''."""

    def __init__(self, seg, t, n_ctrl):
        self.seg = np.asarray(seg, dtype=np.int64)
        self.t = np.asarray(t, dtype=float)
        self.m = len(self.seg)
        self.B = [basis_matrix(self.seg, self.t, n_ctrl, o).tocoo() for o in range(3)]
        self.Bcsr = [b.tocsr() for b in self.B]

    def eval(self, order, C):
        return self.Bcsr[order] @ C

    def rows(self, order, coef, sel, col_of, C_fixed):
        """Rows ``sum_a coef[r, a] * r^(order)(x)[r, a]`` for the points ``sel``.

        Returns (row, col, val) for the variable part (rows numbered 0..len(sel)-1)
        and the constant part (from the fixed endpoints), shape (len(sel),).
        """
        B = self.B[order]
        pos = -np.ones(self.m, dtype=np.int64)
        pos[sel] = np.arange(len(sel))
        keep = pos[B.row] >= 0
        r = pos[B.row[keep]]
        node = B.col[keep]
        w = B.data[keep]
        rows, cols, vals = [], [], []
        const = np.zeros(len(sel))
        cf = coef[sel]
        for a in range(3):
            v = cf[r, a] * w
            col = col_of[node, a]
            fixed = col < 0
            np.add.at(const, r[fixed], v[fixed] * C_fixed[node[fixed], a])
            ok = ~fixed
            rows.append(r[ok])
            cols.append(col[ok])
            vals.append(v[ok])
        return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), const


class _Problem:
    def __init__(self, scenario, C0_m, limits: Limits, opt: RefineOptions):
        self.sc = scenario
        self.lim = limits
        self.opt = opt
        self.n = n = len(C0_m)  # control points C_0..C_m, m = n - 1 segments
        self.nf = nf = n - 2
        self.start = scenario.start / 1000.0
        self.goal = scenario.goal / 1000.0
        self.size = scenario.size / 1000.0
        self.dist = make_distance(scenario, opt.distance, opt.fcl_spacing_m)
        self.R = limits.min_turn_radius_m * (1.0 + opt.curvature_margin) / 1000.0
        self.col_of = -np.ones((n, 3), dtype=np.int64)
        self.col_of[1:-1] = np.arange(3 * nf).reshape(nf, 3)
        pp = opt.points_per_segment
        seg = np.repeat(np.arange(n - 1), pp)
        t = np.tile(np.arange(pp) / pp, n - 1)
        keep = ~((seg == 0) & (t == 0))
        self.cpts = _PointSet(seg[keep], t[keep], n)
        cp = opt.curvature_points_per_segment
        seg = np.repeat(np.arange(n - 1), cp)
        t = np.tile(np.arange(cp) / cp, n - 1)
        keep = ~((seg == 0) & (t == 0))  # r'' = 0 at the start (and at the goal, not sampled)
        self.kpts = _PointSet(seg[keep], t[keep], n)
        self.mc = self.cpts.m
        self.mk = self.kpts.m
        self.nv = 3 * nf
        # with a ceiling, the clearance points carry a second row each (z - h <= ceiling), with slacks
        self.ceiling = limits.max_agl_m is not None
        self.ma = self.mc if self.ceiling else 0
        self.nx = self.nv + self.mc + self.mk + self.ma
        self.sc0 = self.nv
        self.sk0 = self.nv + self.mc
        self.sa0 = self.nv + self.mc + self.mk
        # required clearance per point (km): margin tapered near the endpoints
        L0 = float(np.linalg.norm(np.diff(C0_m, axis=0), axis=1).sum()) / (n - 1)
        u = (self.cpts.seg + self.cpts.t) * L0
        d_s = float(scenario.terrain.clearance(scenario.start)[0])
        d_g = float(scenario.terrain.clearance(scenario.goal)[0])
        c = limits.clearance_m
        margin = opt.margin_m + self.dist.chord_error_m
        room = np.minimum(max(d_s - c, 0.0) + 0.5 * u, max(d_g - c, 0.0) + 0.5 * ((n - 1) * L0 - u))
        self.req = (c + np.minimum(margin, room)) / 1000.0
        if self.ceiling:
            # the ceiling asks the same margin below it, tapered at the ends like the clearance's
            agl_s = float(scenario.terrain.vertical_gap(scenario.start)[0])
            agl_g = float(scenario.terrain.vertical_gap(scenario.goal)[0])
            A = limits.max_agl_m
            room_a = np.minimum(max(A - agl_s, 0.0) + 0.5 * u, max(A - agl_g, 0.0) + 0.5 * ((n - 1) * L0 - u))
            self.ceil_req = (A - np.minimum(opt.margin_m, room_a)) / 1000.0
        self.qp_buffer = opt.qp_buffer_m / 1000.0
        self.C_fixed = np.zeros((n, 3))
        self.C_fixed[0] = self.start
        self.C_fixed[-1] = self.goal
        D2 = sp.diags([np.ones(n - 2), -2 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2], shape=(n - 2, n))
        D1 = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n))
        self.H = (opt.weight_smooth * (D2.T @ D2) + opt.weight_length * (D1.T @ D1)).tocsr()
        self.Hff = self.H[1:-1, 1:-1].toarray()

    def cost(self, C):
        return float(np.sum(C * (self.H @ C)))

    def gradient(self, C):
        """d cost / d free coordinates, laid out like the variables."""
        return (2.0 * (self.H @ C))[1:-1].ravel()

    def nodes(self, xC):
        C = np.empty((self.n, 3))
        C[0] = self.start
        C[-1] = self.goal
        C[1:-1] = xC.reshape(self.nf, 3)
        return C

    def linearize(self, xC):
        """Everything the QP and the merit need at waypoints xC (km)."""
        C = self.nodes(xC)
        q = self.cpts.eval(0, C)
        d_m, nrm = self.dist.query(q * 1000.0)
        d = d_m / 1000.0
        r1 = self.kpts.eval(1, C)
        r2 = self.kpts.eval(2, C)
        sp1 = np.linalg.norm(r1, axis=1)
        tau = r1 / np.maximum(sp1, 1e-12)[:, None]
        an = r2 - np.sum(r2 * tau, axis=1, keepdims=True) * tau
        ann = np.linalg.norm(an, axis=1)
        rho = sp1 * sp1 / self.R
        viol_c = np.maximum(self.req - d, 0.0)
        viol_k = np.maximum(ann - rho, 0.0)
        out = np.maximum(np.maximum(-q, q - self.size).max(axis=1), 0.0)
        lin = dict(C=C, q=q, d=d, nrm=nrm, r1=r1, r2=r2, tau=tau, an=an, ann=ann, sp1=sp1, rho=rho,
                   viol_c=viol_c, viol_k=viol_k, out=out, J=self.cost(C), viol_a=np.zeros(0))
        if self.ceiling:
            xs, ys = q[:, 0] * 1000.0, q[:, 1] * 1000.0
            h = self.sc.terrain.height(xs, ys) / 1000.0
            gx, gy = self.sc.terrain.gradient(xs, ys)
            lin["agl"] = q[:, 2] - h
            lin["agl_row"] = np.column_stack([-np.asarray(gx), -np.asarray(gy), np.ones(len(q))])
            lin["viol_a"] = np.maximum(lin["agl"] - self.ceil_req, 0.0)
        return lin

    def merit(self, lin, mu):
        return lin["J"] + mu * (lin["viol_c"].sum() + lin["viol_k"].sum() + lin["out"].sum() + lin["viol_a"].sum())

    def constraint_rows(self, lin):
        """Step-variable rows ``A z`` with bounds for the clearance and (screened) curvature points.

        Returns A (sparse, slack columns included), lb, ub, the curvature
        point indices that got rows, and which slacks are free (rows violated now).
        """
        mc = self.mc
        C = lin["C"]
        xk = C[1:-1].ravel()
        allc = np.arange(mc)
        nrm = lin["nrm"]
        rc, cc, vc, kc = self.cpts.rows(0, nrm, allc, self.col_of, self.C_fixed)
        Ac = sp.csr_matrix((vc, (rc, cc)), shape=(mc, self.nv))
        # n . q(x_k + z) + s >= n . q0 - d0 + req  ->  n . q(z) (linear part) + s >= req - d0
        # the QP asks for qp_buffer more than the merit does: OSQP's primal tolerance (1e-3 km)
        # then cannot turn into merit violations that reject good steps
        lb_c = self.req + self.qp_buffer - lin["d"]
        # Slack columns only for rows violated now (z = 0 satisfies the others, so they are
        # hard): OSQP converges far faster without slack columns on the satisfied rows.
        vio_c = np.flatnonzero(lb_c > 0.0)
        rows = [rc, vio_c]
        cols = [cc, self.sc0 + vio_c]
        vals = [vc, np.ones(vio_c.size)]
        # curvature rows, for 8 octagon directions d_j in the plane normal to tau (aligned with a_n):
        #   d_j . r''(x) - (2 c / R) r0' . r'(x) - s <= -(c / R) |r0'|^2
        kap = lin["ann"] / np.maximum(lin["sp1"] ** 2, 1e-18)
        sel = np.flatnonzero(kap * self.R >= self.opt.curvature_screen)
        lb_k = np.zeros(0)
        ub_k = np.zeros(0)
        slack_free = np.zeros(self.mc + self.mk + self.ma, dtype=bool)
        slack_free[vio_c] = True
        if sel.size:
            tau = lin["tau"]
            e1 = lin["an"] / np.maximum(lin["ann"], 1e-15)[:, None]
            small = lin["ann"] < 1e-12
            if np.any(small):
                ref = np.where(np.abs(tau[small, 2:3]) < 0.9, np.array([[0.0, 0, 1]]), np.array([[1.0, 0, 0]]))
                v = ref - np.sum(ref * tau[small], axis=1, keepdims=True) * tau[small]
                e1[small] = v / np.linalg.norm(v, axis=1, keepdims=True)
            e2 = np.cross(tau, e1)
            r1 = lin["r1"]
            ns = len(sel)
            rb, cb, vb, kb = self.kpts.rows(1, -(2.0 * _COS8 / self.R) * r1, sel, self.col_of, self.C_fixed)
            vio_k = np.flatnonzero(lin["ann"][sel] > _COS8 * lin["rho"][sel])
            ubs = []
            for j in range(8):
                dj = _OCT[j, 0] * e1 + _OCT[j, 1] * e2
                ra, ca, va, ka = self.kpts.rows(2, dj, sel, self.col_of, self.C_fixed)
                base = mc + j * ns
                rows += [base + ra, base + rb, base + vio_k]
                cols += [ca, cb, self.sk0 + sel[vio_k]]
                vals += [va, vb, -np.ones(vio_k.size)]
                # absolute row value at x_k (variable part) moved to the bound: step form
                Ak = sp.csr_matrix((np.concatenate([va, vb]), (np.concatenate([ra, rb]), np.concatenate([ca, cb]))),
                                   shape=(ns, self.nv))
                ubs.append(-(_COS8 / self.R) * np.sum(r1[sel] ** 2, axis=1) - ka - kb - Ak @ xk)
            ub_k = np.concatenate(ubs)
            lb_k = np.full(8 * ns, -np.inf)
            slack_free[mc + sel[vio_k]] = True
        nrows = mc + 8 * sel.size
        lb_a = ub_a = np.zeros(0)
        if self.ceiling:
            # the height above ground linearised: agl0 + row . dq - s <= ceiling requirement (- the QP buffer)
            ra, ca, va, _ka = self.cpts.rows(0, lin["agl_row"], allc, self.col_of, self.C_fixed)
            ub_a = self.ceil_req - self.qp_buffer - lin["agl"]
            vio_a = np.flatnonzero(ub_a < 0.0)
            rows += [nrows + ra, nrows + vio_a]
            cols += [ca, self.sa0 + vio_a]
            vals += [va, -np.ones(vio_a.size)]
            lb_a = np.full(mc, -np.inf)
            slack_free[self.mc + self.mk + vio_a] = True
            nrows += mc
        A = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(nrows, self.nx))
        lb = np.concatenate([lb_c, lb_k, lb_a])
        ub = np.concatenate([np.full(mc, np.inf), ub_k, ub_a])
        return A, lb, ub, sel, slack_free

    def model(self, Av, lb, ub, sel, z, C, mu):
        """Model merit at step z: cost + mu * sum of linearised violations (rows without slack)."""
        Ax = Av @ z[:self.nv]
        mc = self.mc
        vc = np.maximum(lb[:mc] - self.qp_buffer - Ax[:mc], 0.0)  # the merit's requirement
        vk = 0.0
        nk = 8 * sel.size
        if sel.size:
            vk = np.maximum((Ax[mc:mc + nk] - ub[mc:mc + nk]).reshape(8, sel.size).max(axis=0), 0.0).sum()
        va = 0.0
        if self.ceiling:
            va = np.maximum(Ax[mc + nk:] - ub[mc + nk:] - self.qp_buffer, 0.0).sum()
        return self.cost(C) + mu * (vc.sum() + vk + va)


def _solve_qp(prog, x_var, guess, solver_name, opt):
    """Solve one QP: (x or None, solver used, status text, exact).

    OSQP's "solved" and "solved inaccurate" count as exact; at its iteration
    limit the last iterate is still returned as a candidate step (exact =
    False: the SCP's merit test decides whether it helps, and an inexact QP
    never declares convergence). Anything else, or a non-finite solution,
    falls back to Clarabel.
    """
    from pydrake.solvers import ClarabelSolver, OsqpSolver, SolverOptions

    order = [solver_name] + (["clarabel"] if solver_name == "osqp" else [])
    last = "not solved"
    for name in order:
        so = SolverOptions()
        if name == "osqp":
            solver = OsqpSolver()
            sid = OsqpSolver.id()
            so.SetOption(sid, "eps_abs", float(opt.osqp_eps_abs))
            so.SetOption(sid, "eps_rel", float(opt.osqp_eps_rel))
            so.SetOption(sid, "max_iter", int(opt.osqp_max_iter))
            so.SetOption(sid, "polishing", 1)
            # Ruiz equilibration slows OSQP down here by 10x (measured): the rows are
            # already well scaled (unit normals, km units)
            so.SetOption(sid, "scaling", 0)
        else:
            solver = ClarabelSolver()
        try:
            res = solver.Solve(prog, guess, so)
        except Exception as exc:  # a solver error is a status, not an exception
            last = f"{name} raised {type(exc).__name__}: {exc}"
            continue
        x = res.GetSolution(x_var)
        ok = exact = res.is_success()
        status = str(res.get_solution_result())
        if name == "osqp":
            det = res.get_solver_details()
            sv = det.status_val
            exact = sv in (_OSQP_SOLVED, _OSQP_SOLVED_INACCURATE)
            ok = exact or sv == _OSQP_MAX_ITER
            status = f"osqp status_val {sv}, {det.iter} iterations"
        if ok and np.isfinite(x).all():
            return x, name, status, exact
        last = f"{name}: {status}"
    return None, "none", last, False


def scp_optimize(scenario, seed, limits: Limits, opt: RefineOptions, v_start=None, v_end=None
                 ) -> OptimizerOutcome:
    """Run the SCP from a seed path: the optimised waypoints, dense samples of their curve, diagnostics.

    ``v_start`` / ``v_end``: non-zero velocity vectors whose directions the
    curve's tangent must follow at the start / goal (None: no constraint,
    the at-rest formulation; their magnitudes are the time
    parametrisation's business). An unusable seed gives status
    "invalid_seed" and no samples.
    """
    from pydrake.solvers import MathematicalProgram

    t0 = time.perf_counter()
    try:
        C0 = resample_seed(scenario, seed, opt)
    except ValueError as exc:
        return OptimizerOutcome("scp", "invalid_seed", str(exc), 0, np.vstack([scenario.start, scenario.goal]))
    rays = []
    if v_start is not None and v_end is not None and len(C0) < 4:
        return OptimizerOutcome("scp", "solver_failed", f"a start and an end velocity need at least 4 waypoints "
                                f"(got {len(C0)}: raise n_waypoints)", 0, C0)
    if v_start is not None or v_end is not None:
        rays, C0 = _boundary_rays(C0, scenario.size, v_start, v_end)
    prob = _Problem(scenario, C0, limits, opt)
    nf, nx, nv, mc, mk = prob.nf, prob.nx, prob.nv, prob.mc, prob.mk
    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(nx, "z")
    lam = float(opt.trust_weight)
    eye = np.eye(nf)
    costs = [prog.AddQuadraticCost(2.0 * prob.Hff + lam * eye, np.zeros(nf), z[a:nv:3], is_convex=True)
             for a in range(3)]
    mu = float(opt.penalty)
    slack_cost = prog.AddLinearCost(np.full(nx - nv, mu), 0.0, z[nv:])
    # the waypoints' box; OSQP holds its bounds only to its tolerance (a waypoint on the top face came out 0.07 mm
    # above it, and the final check rightly refused the trajectory), so each step is projected onto it too
    world_lo = np.zeros(nv)
    world_hi = np.tile(prob.size, nf)
    box = opt.max_step_m / 1000.0
    step_box = prog.AddBoundingBoxConstraint(-np.full(nv, box), np.full(nv, box), z[:nv])
    slack_box = prog.AddBoundingBoxConstraint(np.zeros(nx - nv), np.zeros(nx - nv), z[nv:])
    lincon = None
    g_cur = None
    bcon = None
    if rays:
        # hard rows on the step of each pinned waypoint: e1 . z = e2 . z = 0, w . z >= lam_min - lam
        br, bc, bv = [], [], []
        for r, ray in enumerate(rays):
            cols = prob.col_of[ray.node]
            for j, vec in enumerate((ray.e1, ray.e2, ray.w)):
                br += [3 * r + j] * 3
                bc += list(cols)
                bv += list(vec)
        Ab = sp.csc_matrix((bv, (br, bc)), shape=(3 * len(rays), nx))
        bcon = prog.AddLinearConstraint(Ab, np.zeros(3 * len(rays)), np.zeros(3 * len(rays)), z)

    def project(x):
        """Pinned waypoints back onto their rays, exactly."""
        x = x.copy()
        for ray in rays:
            i = prob.col_of[ray.node, 0]
            x[i:i + 3] = ray.project(x[i:i + 3])
        return x

    def set_boundary(lin):
        lb_b, ub_b = [], []
        for ray in rays:
            lam_now = float((lin["C"][ray.node] - ray.anchor) @ ray.w)
            lb_b += [0.0, 0.0, ray.lam_min - lam_now]
            ub_b += [0.0, 0.0, np.inf]
        bcon.evaluator().set_bounds(np.array(lb_b), np.array(ub_b))
    # Solve() wants the initial guess in prog.decision_variables() order (z is the only
    # variable block, so this is the identity, but do not rely on it)
    order = prog.FindDecisionVariableIndices(z)
    perm = None if np.array_equal(order, np.arange(nx)) else order

    def set_weight():
        for a in range(3):
            costs[a].evaluator().UpdateCoefficients(2.0 * prob.Hff + lam * eye, g_cur[a::3])

    def set_iterate(lin):
        """Linearise at ``lin``: gradient, rows, step box, slack only where violated now."""
        nonlocal lincon, g_cur
        g_cur = prob.gradient(lin["C"])
        set_weight()
        A, lb, ub, sel, slack_free = prob.constraint_rows(lin)
        if lincon is None:
            lincon = prog.AddLinearConstraint(A, lb, ub, z)
        else:
            lincon.evaluator().UpdateCoefficients(A, lb, ub)
        xC = lin["C"][1:-1].ravel()
        step_box.evaluator().set_bounds(np.maximum(world_lo - xC, -box), np.minimum(world_hi - xC, box))
        # z = 0 satisfies every row that holds now, so those rows are hard (no slack: a much
        # easier QP for OSQP); rows violated now get a slack, so the QP is always feasible.
        slack_box.evaluator().set_bounds(np.zeros(nx - nv), np.where(slack_free, np.inf, 0.0))
        if bcon is not None:
            set_boundary(lin)
        return A, lb, ub, sel

    def clean(l):
        return (l["viol_c"].max(initial=0.0) <= 1e-4  # km: 0.1 m into the internal margin
                and l["viol_a"].max(initial=0.0) <= 1e-4
                and (l["viol_k"] / np.maximum(l["rho"], 1e-12)).max(initial=0.0) <= 1e-3
                and l["out"].max(initial=0.0) <= 1e-9)  # km: what the final check allows

    xC = (C0[1:-1] / 1000.0).ravel()
    tl = time.perf_counter()
    lin = prob.linearize(xC)
    t_lin = time.perf_counter() - tl
    A, lb, ub, sel = set_iterate(lin)
    phi = prob.merit(lin, mu)
    history = []
    status = "max_iterations"
    message = f"stopped at the iteration limit ({opt.max_iterations} QPs)"
    it = 0
    n_fail = 0
    t_qp = 0.0
    solvers_used: dict = {}
    zero = np.zeros(nx)
    while it < opt.max_iterations:
        it += 1
        guess = np.zeros(nx)
        guess[nv:nv + mc] = np.maximum(lb[:mc], 0.0)
        if perm is not None:
            g_ordered = np.empty(nx)
            g_ordered[order] = guess
            guess = g_ordered
        tq = time.perf_counter()
        znew, used, qstat, exact = _solve_qp(prog, z, guess, opt.solver, opt)
        dtq = time.perf_counter() - tq
        t_qp += dtq
        solvers_used[used] = solvers_used.get(used, 0) + 1
        if znew is None:
            n_fail += 1
            history.append(dict(it=it, event="qp_failed", detail=qstat, weight=lam, mu=mu, qp_time_s=dtq))
            lam *= 10.0
            if lam > opt.trust_weight_max or n_fail >= 5:
                status = "solver_failed"
                message = f"QP solver failed ({qstat})"
                break
            set_weight()
            continue
        dC = znew[:nv]
        xC_new = np.clip(xC + dC, world_lo, world_hi)
        if rays:
            xC_new = project(xC_new)
        C_new = prob.nodes(xC_new)
        Av = A[:, :nv]
        pred = prob.model(Av, lb, ub, sel, zero, lin["C"], mu) - prob.model(Av, lb, ub, sel, znew, C_new, mu)
        tl = time.perf_counter()
        lin_new = prob.linearize(xC_new)
        t_lin += time.perf_counter() - tl
        phi_new = prob.merit(lin_new, mu)
        actual = phi - phi_new
        ratio = actual / pred if pred > 1e-15 else (1.0 if actual >= 0 else -np.inf)
        step = float(np.abs(dC).max()) if nf else 0.0
        history.append(dict(it=it, merit=phi, pred=pred, actual=actual, ratio=ratio, weight=lam,
                            step_km=step, mu=mu, viol_c_m=float(lin["viol_c"].max(initial=0.0)) * 1000,
                            viol_k_rel=float((lin["viol_k"] / np.maximum(lin["rho"], 1e-12)).max(initial=0.0)),
                            curv_rows=int(sel.size), solver=used, qp=qstat, qp_time_s=dtq))
        tol = opt.convergence_tol * (1.0 + abs(phi))
        # a step that really lowers the merit is taken even when an inexact QP under-predicted it
        accepted = (ratio >= opt.accept_ratio and actual > -tol) or (pred <= 0.0 and actual > tol)
        if accepted:
            xC, lin, phi = xC_new, lin_new, phi_new
            if not exact:
                lam *= 3.0  # an easier QP next time
            elif ratio > 0.75:
                lam = max(lam / 3.0, opt.trust_weight_min)
            elif ratio < 0.25:
                lam *= 3.0
        else:
            lam *= 10.0
        small = exact and ((pred <= tol and actual <= tol) or (accepted and abs(actual) <= tol))
        if small and lam <= opt.trust_weight * 10.0:
            # the model sees no more progress at this penalty (with a step that was not held back)
            if clean(lin):
                status, message = "converged", f"converged after {it} QPs"
                break
            if mu < opt.penalty_max:
                mu = min(mu * opt.penalty_growth, opt.penalty_max)
                slack_cost.evaluator().UpdateCoefficients(np.full(nx - nv, mu), 0.0)
                phi = prob.merit(lin, mu)
                A, lb, ub, sel = set_iterate(lin)
                continue
            status = "converged"
            message = f"converged after {it} QPs with violations left at the maximum penalty"
            break
        if lam > opt.trust_weight_max:
            status = "converged" if clean(lin) else "trust_region_collapsed"
            message = f"trust region collapsed after {it} QPs (step weight {lam:.3g})"
            break
        if accepted:
            A, lb, ub, sel = set_iterate(lin)
        else:
            set_weight()
    C = lin["C"] * 1000.0
    C[0], C[-1] = scenario.start, scenario.goal
    info = dict(n_waypoints=prob.n, n_variables=nx, n_rows=int(A.shape[0]),
                clearance_points=prob.mc, curvature_points=prob.mk, final_penalty=mu,
                final_trust_weight=lam, qp_time_s=t_qp, linearize_time_s=t_lin,
                scp_time_s=time.perf_counter() - t0, solvers=solvers_used, distance=prob.dist.name,
                chord_error_m=prob.dist.chord_error_m,
                max_violation_clearance_m=float(lin["viol_c"].max(initial=0.0) * 1000.0),
                max_violation_ceiling_m=float(lin["viol_a"].max(initial=0.0) * 1000.0),
                max_violation_curvature_rel=float((lin["viol_k"] / np.maximum(lin["rho"], 1e-12)).max(initial=0.0)))
    if rays:
        info["boundary_rays"] = [dict(node=r.node, direction=r.w.tolist(), lambda_min_m=r.lam_min * 1000.0,
                                      lambda_m=float((C[r.node] - r.anchor * 1000.0) @ r.w)) for r in rays]
    ts = time.perf_counter()
    samples, kappa = dense_samples(C, opt.sample_spacing_m)
    info["sampling_time_s"] = time.perf_counter() - ts
    return OptimizerOutcome("scp", status, message, it, C, samples_m=samples, curvature_per_m=kappa,
                            history=history, info=info)
