#!/usr/bin/env python3
"""Re-solve crowdspec OCP exports with reference solvers (IPOPT and FATROP through CasADi).

Reads a file written by `crowdspec bench planner --export FILE` or `crowdspec replay --export
FILE` (schema: book/src/ocp-export.md), builds each instance as that page states (multiple
shooting with one classical RK4 step per interval, the collision rows of
`settings.constraint`, the walls, the per-step slacks with the same exact penalties) and

1. checks the model against ours: our solution's cost recomputed here must equal the exported
   `cost` to COST_CHECK_REL relative, and the dynamics defects of our states under this RK4 must
   equal the exported `defects` (those of our RK4) to DEFECT_CHECK_ABS;
2. solves it with IPOPT (tol 1e-8) started from our solution and compares the objectives;
3. solves it with FATROP started from the guess our solve started from and compares the
   solve times;
4. for unsolved instances (`solved_with_slack`, `iteration_limit`), solves it again with IPOPT
   from our solution and from a cold start (zero-input roll-out), with the slacks (penalised)
   and with the slacks fixed to zero, and says whether any finds a plan without slack.

Usage: resolve.py EXPORT.json [--jit] [--table FILE.tsv] [--json FILE.json] [--no-fatrop]
                   [--fatrop-tol TOL] [--episodes SUBSTRING]
       resolve.py --rows ROWS.json        (summarise an earlier --json file again)
See tools/reference/README.md.
"""

import argparse
import atexit
import json
import math
import os
import shutil
import statistics
import sys
import tempfile
import time
from statistics import NormalDist

import casadi as ca
import numpy as np

NX, NU = 7, 2
# IPOPT's tolerance for the re-solves (the figure).
IPOPT_TOL = 1e-8
# FATROP's tolerance for the timing comparison (our QPs are solved to 1e-6).
FATROP_TOL_DEFAULT = 1e-6
# The same-basin IPOPT solve: started from our solution with the barrier parameter this small
# and our point pushed this little into the interior, so that it stays in our solution's basin
# (IPOPT's defaults, mu_init 0.1 and bound_push 1e-2, move the start far enough to reach
# another local optimum: measured in book/src/planner-bench.md).
WARM_MU_INIT = 1e-8
WARM_BOUND_PUSH = 1e-10
# IPOPT "finds a lower cost" when our objective exceeds IPOPT's by more than this, relative...
LOWER_REL = 1e-6
# ...and by more than this absolutely (near the goal the objective is ~1e-8 and its relative
# difference is rounding).
LOWER_ABS = 1e-9
# The model check: recomputed cost vs the exported one (relative), and our states' defects
# under this RK4 vs the exported defects of our RK4 (absolute, in the states' units).
COST_CHECK_REL = 1e-9
# The first schema whose segment rows hold along each move (the segments' end points keep
# clear of the move from p_{k-1} to p_k).
SCHEMA_SWEPT = 4
DEFECT_CHECK_ABS = 1e-12
# A plan "has zero slack" when every collision and wall slack is at most this (m); the
# planner's own `slack_tol_m` is 1e-5.
ZERO_SLACK_M = 1e-6
# Timed FATROP solves per instance (the minimum is reported).
FATROP_REPEATS = 3
UNSOLVED = ("solved_with_slack", "iteration_limit")
CONVERGED_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


# ----------------------------------------------------------------------------- model


def continuous(x, u, b):
    """Right-hand side of the bicycle (src/plan/dynamics.rs `continuous`)."""
    phi, vx, vy, r, delta = x[2], x[3], x[4], x[5], x[6]
    f, dd = u[0], u[1]
    wheelbase = b["l_rear_m"] + b["l_front_m"]
    s, c = ca.sin(phi), ca.cos(phi)
    ax = f / b["mass_kg"]
    w = dd * vx + delta * ax
    return ca.vertcat(
        vx * c - vy * s,
        vx * s + vy * c,
        r,
        ax,
        w * b["l_rear_m"] / wheelbase,
        w / wheelbase,
        dd,
    )


def rk4_function(settings):
    """One classical RK4 step of `dt_s` with the input held (`rk4_step`), as a CasADi
    function of (x, u)."""
    b, h = settings["bicycle"], settings["dt_s"]
    x, u = ca.SX.sym("x", NX), ca.SX.sym("u", NU)
    k1 = continuous(x, u, b)
    k2 = continuous(x + k1 * (0.5 * h), u, b)
    k3 = continuous(x + k2 * (0.5 * h), u, b)
    k4 = continuous(x + k3 * h, u, b)
    nxt = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
    return ca.Function("rk4", [x, u], [nxt])


def ocp_cost(inst, xs, us):
    """The objective without the slack penalties (`merit::cost`), for numbers or symbols."""
    w = inst["settings"]["weights"]
    n = inst["settings"]["horizon_steps"]
    ref = inst["reference"]
    c = 0.0
    for k in range(n + 1):
        scale = w["terminal_scale"] if k == n else 1.0
        for i in range(NX):
            e = xs[k][i] - ref[i]
            c += scale * w["q"][i] * e * e
    prev = inst["u_prev"]
    for k in range(n):
        for i in range(NU):
            du = us[k][i] - prev[i]
            c += w["r"][i] * us[k][i] * us[k][i] + w["s"][i] * du * du
        prev = us[k]
    return c


def lambda_max(c):
    """Largest eigenvalue of the symmetric part of a row-major 2x2 `[s_xx, s_xy, s_yx, s_yy]`
    (numbers or symbols), clamped at 0."""
    a, d, b = c[0], c[3], 0.5 * (c[1] + c[2])
    return ca.fmax(0.5 * (a + d) + ca.sqrt(0.25 * (a - d) ** 2 + b * b), 0.0)


def barrier(p, mu, cov, r, a0):
    """`h(p) = ||p - mu|| - (r + a0 + sqrt(lambda_max))`."""
    return ca.norm_2(p - mu) - (r + a0 + ca.sqrt(lambda_max(cov)))


def collision_value(settings, track, k, p, p_prev):
    """`g_ik` of book/src/ocp-export.md at step k (1..N), robot positions p_k and p_{k-1};
    `track` holds `radius_m`, `mean[k]` (2-vectors) and `cov[k]` (row-major 4-vectors) as
    numbers or symbols."""
    c = settings["constraint"]
    r = settings["robot_radius_m"]
    a0 = track["radius_m"]
    mu, cov = track["mean"][k], track["cov"][k]
    if c["kind"] == "hard":
        return ca.norm_2(p - mu) - (r + a0 + c["sigma_multiple"] * ca.sqrt(lambda_max(cov)))
    if c["kind"] == "chance":
        d = p - mu
        rho = ca.norm_2(d)
        off = 0.5 * (cov[1] + cov[2])
        var = ca.fmax(cov[0] * d[0] ** 2 + 2.0 * off * d[0] * d[1] + cov[3] * d[1] ** 2, 0.0)
        z = NormalDist().inv_cdf(1.0 - c["delta"])
        return rho - ca.sqrt(var) / rho * z - (r + a0)
    if c["kind"] == "cbf":
        now = barrier(p, mu, cov, r, a0)
        prev = barrier(p_prev, track["mean"][k - 1], track["cov"][k - 1], r, a0)
        return now - (1.0 - c["gamma"]) * prev
    raise ValueError(f"unknown constraint kind {c['kind']}")


def segment_distance(p, seg):
    """Distance from p to the segment `[ax, ay, bx, by]` (numbers or symbols)."""
    a = ca.vertcat(seg[0], seg[1])
    e = ca.vertcat(seg[2] - seg[0], seg[3] - seg[1])
    ee = ca.fmax(e[0] ** 2 + e[1] ** 2, 1e-24)
    t = ca.fmin(ca.fmax(ca.dot(p - a, e) / ee, 0.0), 1.0)
    return ca.norm_2(p - (a + t * e))


class Data:
    """The instance data the NLP's expressions use (the cost's reference and `u_prev`, the
    selected tracks, the walls) as CasADi parameters, so that one NLP (and one compiled
    solver) serves every instance of the same shape; bounds and `x0` enter as `lbg`/`ubg`."""

    def __init__(self, n, k, planes, segments):
        self.ref = ca.SX.sym("ref", NX)
        self.u_prev = ca.SX.sym("u_prev", NU)
        self.tracks = []
        parts = [self.ref, self.u_prev]
        for j in range(k):
            rad = ca.SX.sym(f"a{j}")
            mean = [ca.SX.sym(f"mu{j}_{i}", 2) for i in range(n + 1)]
            cov = [ca.SX.sym(f"cov{j}_{i}", 4) for i in range(n + 1)]
            self.tracks.append({"radius_m": rad, "mean": mean, "cov": cov})
            parts += [rad] + mean + cov
        self.planes = [ca.SX.sym(f"hp{h}", 3) for h in range(planes)]
        self.segments = [ca.SX.sym(f"seg{h}", 4) for h in range(segments)]
        parts += self.planes + self.segments
        self.p = ca.vertcat(*parts)

    @staticmethod
    def values(inst):
        """The parameter vector of an instance, in the order of `p`."""
        out = list(inst["reference"]) + list(inst["u_prev"])
        tracks = {t["index"]: t for t in inst["pedestrians"]}
        for i in inst["selected"]:
            t = tracks[i]
            out.append(t["radius_m"])
            for m in t["mean"]:
                out += list(m)
            for c in t["cov"]:
                out += list(c)
        for hp in inst["half_planes"]:
            out += list(hp)
        for seg in inst.get("wall_segments", []):
            out += list(seg)
        return np.array(out, dtype=float)


# ----------------------------------------------------------------------------- the NLP


class Template:
    """The NLP of one instance shape, in stage order `[x_0, v_0, x_1, v_1, .., x_N]` with
    `v_k = [F, ddelta, s_{k+1}, w_{k+1}]` (the slacks of step k + 1 are stage k's controls; no
    slacks when `slack` is False, no `w` without walls). Every row of step k + 1 belongs to
    stage k; with `composed` its position is `RK4(x_k, u_k)` (FATROP's stage structure: the
    CBF couples p_k and p_{k+1}), else `x_{k+1}` itself (the same feasible set). Rows per
    stage: the gap-closing dynamics rows first (FATROP's structure detection wants them
    there), then `x_0` (stage 0) or the `vx`/`delta` bounds of `x_k`, the input bounds, the
    slack signs, the collision rows, the half-planes, the segments."""

    def __init__(self, s, k, planes, segments, slack, composed, swept):
        self.n = n = s["horizon_steps"]
        self.walls = planes + segments
        self.k = k
        self.slack = slack
        self.nv = NU + ((1 + (1 if self.walls else 0)) if slack else 0)
        self.data = d = Data(n, k, planes, segments)
        self.rk4 = rk4_function(s)
        xs = [ca.SX.sym(f"x{i}", NX) for i in range(n + 1)]
        vs = [ca.SX.sym(f"v{i}", self.nv) for i in range(n)]
        parts = []
        for i in range(n):
            parts += [xs[i], vs[i]]
        parts.append(xs[n])
        self.w = ca.vertcat(*parts)
        g, kinds = [], []
        m = s.get("wall_margin_m", 0.0)
        r = s["robot_radius_m"]
        for i in range(n + 1):
            x = xs[i]
            if i < n:
                nxt = self.rk4(x, vs[i][:NU])
                g += [xs[i + 1][j] - nxt[j] for j in range(NX)]
                kinds += [("gap",)] * NX
            if i == 0:
                g += [x[j] for j in range(NX)]
                kinds += [("x0", j) for j in range(NX)]
            else:
                g += [x[3], x[6]]
                kinds += [("vx", i), ("delta", i)]
            if i == n:
                break
            v = vs[i]
            g += [v[0], v[1]]
            kinds += [("force",), ("steer_rate",)]
            sk = v[NU] if slack else 0.0
            wk = v[NU + 1] if (slack and self.walls) else 0.0
            if slack:
                g.append(sk)
                kinds.append(("nonneg",))
                if self.walls:
                    g.append(wk)
                    kinds.append(("nonneg",))
            p_next = nxt[:2] if composed else xs[i + 1][:2]
            p_now = x[:2]
            for tr in d.tracks:
                g.append(collision_value(s, tr, i + 1, p_next, p_now) + sk)
                kinds.append(("nonneg",))
            for hp in d.planes:
                g.append(hp[0] * p_next[0] + hp[1] * p_next[1] - hp[2] + m - wk)
                kinds.append(("nonpos",))
            for seg in d.segments:
                g.append(segment_distance(p_next, seg) - (r + m) + wk)
                kinds.append(("nonneg",))
                if swept:
                    # schema 4: the segment's end points keep clear of the move too
                    move = [p_now[0], p_now[1], p_next[0], p_next[1]]
                    r_pass = ca.fmin(r + m, segment_distance(p_now, seg)) if i == 0 else r + m
                    for e in (ca.vertcat(seg[0], seg[1]), ca.vertcat(seg[2], seg[3])):
                        g.append(segment_distance(e, move) - r_pass + wk)
                        kinds.append(("nonneg",))
        self.g = ca.vertcat(*g)
        self.kinds = kinds
        self.equality = [kd[0] in ("gap", "x0") for kd in kinds]
        pseudo = {"settings": s, "reference": d.ref, "u_prev": d.u_prev}
        cost = ocp_cost(pseudo, xs, [v[:NU] for v in vs])
        pen = 0.0
        if slack:
            pen = s["slack_penalty"] * sum(v[NU] for v in vs)
            if self.walls:
                pen += s["wall_slack_penalty"] * sum(v[NU + 1] for v in vs)
        self.f = cost + pen
        self.solvers = {}

    def bounds(self, inst):
        """`(lbg, ubg)` of an instance."""
        b = inst["settings"]["bicycle"]
        lo, hi = [], []
        for kd in self.kinds:
            if kd[0] == "gap":
                lo.append(0.0), hi.append(0.0)
            elif kd[0] == "x0":
                lo.append(inst["x0"][kd[1]]), hi.append(inst["x0"][kd[1]])
            elif kd[0] == "vx":
                lo.append(inst["vx_min"][kd[1] - 1]), hi.append(inst["vx_max"][kd[1] - 1])
            elif kd[0] == "delta":
                lo.append(inst["delta_min"][kd[1] - 1]), hi.append(inst["delta_max"][kd[1] - 1])
            elif kd[0] == "force":
                lo.append(-b["max_force_n"]), hi.append(b["max_force_n"])
            elif kd[0] == "steer_rate":
                lo.append(-b["max_steer_rate_rad_s"]), hi.append(b["max_steer_rate_rad_s"])
            elif kd[0] == "nonneg":
                lo.append(0.0), hi.append(ca.inf)
            else:
                lo.append(-ca.inf), hi.append(0.0)
        return lo, hi

    def solver(self, name, tol, jit):
        """The nlpsol of this shape (built once per solver and tolerance)."""
        key = (name, tol, jit)
        if key not in self.solvers:
            nlp = {"x": self.w, "p": self.data.p, "f": self.f, "g": self.g}
            opts = {"print_time": False, "calc_lam_p": False}
            if jit:
                # CasADi writes the generated C next to the working directory: main()
                # runs in a temporary folder when --jit is given
                opts.update({"jit": True, "compiler": "shell",
                             "jit_options": {"flags": ["-O2"], "verbose": False}})
            if name in ("ipopt", "ipopt_warm"):
                opts["ipopt"] = {"tol": tol, "print_level": 0, "max_iter": 3000, "sb": "yes"}
                if name == "ipopt_warm":
                    opts["ipopt"].update({"mu_init": WARM_MU_INIT, "bound_push": WARM_BOUND_PUSH,
                                          "bound_frac": WARM_BOUND_PUSH})
            else:
                opts.update({"structure_detection": "auto", "equality": self.equality,
                             "fatrop": {"tol": tol, "print_level": 0, "max_iter": 3000}})
            plugin = "ipopt" if name == "ipopt_warm" else name
            self.solvers[key] = ca.nlpsol(name, plugin, nlp, opts)
        return self.solvers[key]


TEMPLATES = {}
_JIT_DIR = []


def jit_dir():
    """A temporary folder for the compiled functions (removed at exit)."""
    if not _JIT_DIR:
        _JIT_DIR.append(tempfile.mkdtemp(prefix="resolve-jit-"))
        atexit.register(shutil.rmtree, _JIT_DIR[0], True)
    return _JIT_DIR[0]

# The settings that enter the NLP (the rest are our solver's own: mode, tolerances, ...).
MODEL_SETTINGS = ("horizon_steps", "dt_s", "constraint", "weights", "robot_radius_m",
                  "bicycle", "slack_penalty", "wall_slack_penalty", "wall_margin_m")


class Ocp:
    """One instance: its shape's [`Template`] with the instance's parameters and bounds."""

    def __init__(self, inst, slack=True, composed=False):
        self.inst = inst
        s = inst["settings"]
        planes = len(inst["half_planes"])
        segments = len(inst.get("wall_segments", []))
        model = {f: s.get(f) for f in MODEL_SETTINGS}
        swept = inst.get("schema_version", SCHEMA_SWEPT) >= SCHEMA_SWEPT
        key = (json.dumps(model, sort_keys=True), len(inst["selected"]), planes, segments,
               slack, composed, swept)
        if key not in TEMPLATES:
            TEMPLATES[key] = Template(s, len(inst["selected"]), planes, segments, slack,
                                      composed, swept)
        self.t = t = TEMPLATES[key]
        self.n, self.nv, self.walls, self.slack = t.n, t.nv, t.walls, t.slack
        self.rk4 = t.rk4
        self.equality = t.equality
        self.lbg, self.ubg = t.bounds(inst)
        self.p = Data.values(inst)

    def vector(self, it):
        """The NLP variable vector of an exported iterate (states, inputs, slacks)."""
        out = []
        n = self.n
        slack = it.get("slack") or [0.0] * n
        wall = it.get("wall_slack") or [0.0] * n
        for k in range(n):
            out += list(it["states"][k])
            out += list(it["inputs"][k])
            if self.slack:
                out.append(max(slack[k], 0.0))
                if self.walls:
                    out.append(max(wall[k], 0.0))
        out += list(it["states"][n])
        return np.array(out, dtype=float)

    def split(self, w):
        """(states, inputs, slack, wall_slack) of an NLP variable vector."""
        w = np.asarray(w).ravel()
        step = NX + self.nv
        xs, us, sl, wl = [], [], [], []
        for k in range(self.n):
            blk = w[k * step:(k + 1) * step]
            xs.append(blk[:NX])
            us.append(blk[NX:NX + NU])
            sl.append(blk[NX + NU] if self.slack else 0.0)
            wl.append(blk[NX + NU + 1] if (self.slack and self.walls) else 0.0)
        xs.append(w[self.n * step:])
        return xs, us, sl, wl

    def objective(self, it):
        """(cost without penalty, objective with penalty) of an iterate."""
        s = self.inst["settings"]
        cost = ocp_cost(self.inst, it["states"], it["inputs"])
        pen = s["slack_penalty"] * sum(max(v, 0.0) for v in it.get("slack") or [])
        pen += s["wall_slack_penalty"] * sum(max(v, 0.0) for v in it.get("wall_slack") or [])
        return cost, cost + pen



def cold_start(inst):
    """The zero-input roll-out from x0, zero slacks."""
    f = rk4_function(inst["settings"])
    n = inst["settings"]["horizon_steps"]
    xs = [np.array(inst["x0"], dtype=float)]
    us = [np.zeros(NU) for _ in range(n)]
    for k in range(n):
        xs.append(np.array(f(xs[-1], us[k])).ravel())
    return {"states": xs, "inputs": us, "slack": [0.0] * n, "wall_slack": [0.0] * n}


# ----------------------------------------------------------------------------- solvers


def run_solver(ocp, solver, start):
    """Solve from `start`; the result with our objective of the solution and the time."""
    t0 = time.perf_counter()
    sol = solver(x0=ocp.vector(start), p=ocp.p, lbg=ocp.lbg, ubg=ocp.ubg)
    wall = time.perf_counter() - t0
    st = solver.stats()
    xs, us, sl, wl = ocp.split(sol["x"])
    it = {"states": xs, "inputs": us, "slack": sl, "wall_slack": wl}
    cost, obj = ocp.objective(it)
    status = st.get("return_status", "?")
    return {
        "status": status,
        "ok": bool(st.get("success", False)) or status in CONVERGED_OK,
        "cost": cost,
        "objective": obj,
        "max_slack": max(max(sl), max(wl)) if sl else 0.0,
        "time_s": st.get("t_wall_total", wall),
        "iterations": st.get("iter_count", -1),
    }


def ipopt_solve(ocp, start, warm=False):
    """IPOPT from `start`: with its default start-up, or (`warm`) kept in `start`'s basin."""
    name = "ipopt_warm" if warm else "ipopt"
    return run_solver(ocp, ocp.t.solver(name, IPOPT_TOL, False), start)


def fatrop_solve(ocp, start, tol, jit=False):
    """The fastest of FATROP_REPEATS solves from `start`."""
    solver = ocp.t.solver("fatrop", tol, jit)
    runs = [run_solver(ocp, solver, start) for _ in range(FATROP_REPEATS)]
    return min(runs, key=lambda r: r["time_s"])


# ----------------------------------------------------------------------------- checks


def model_check(inst, ocp):
    """(relative cost error, largest |our defect - this RK4's defect|, largest defect)."""
    sol = inst["solution"]
    cost = ocp_cost(inst, sol["states"], sol["inputs"])
    rel = abs(cost - sol["cost"]) / max(abs(sol["cost"]), 1e-300)
    worst_diff, worst = 0.0, 0.0
    for k in range(ocp.n):
        nxt = np.array(ocp.rk4(sol["states"][k], sol["inputs"][k])).ravel()
        d = np.array(sol["states"][k + 1]) - nxt
        worst = max(worst, float(np.max(np.abs(d))))
        if sol.get("defects"):
            worst_diff = max(worst_diff, float(np.max(np.abs(d - np.array(sol["defects"][k])))))
        else:
            worst_diff = math.nan
    return rel, worst_diff, worst


def zero_slack(res):
    return res["ok"] and res["max_slack"] <= ZERO_SLACK_M


def resolve_instance(name, inst, args):
    sol = inst["solution"]
    row = {"episode": name, "step": inst["step"], "status": sol["status"],
           "mode": inst["settings"]["mode"], "constraint": inst["settings"]["constraint"]["kind"]}
    ocp = Ocp(inst)
    row["cost_rel_err"], row["defect_diff"], row["defect_max"] = model_check(inst, ocp)
    ours = {"states": sol["states"], "inputs": sol["inputs"], "slack": sol["slack"],
            "wall_slack": sol.get("wall_slack") or []}
    row["our_cost"], row["our_objective"] = ocp.objective(ours)
    row["our_time_s"] = (sol.get("timing") or {}).get("solve_time_s", math.nan)
    ip = ipopt_solve(ocp, ours)
    row["ipopt_status"], row["ipopt_ok"] = ip["status"], ip["ok"]
    row["ipopt_cost"], row["ipopt_objective"] = ip["cost"], ip["objective"]
    row["ipopt_time_s"], row["ipopt_max_slack"] = ip["time_s"], ip["max_slack"]
    diff = row["our_objective"] - ip["objective"]
    row["rel_diff"] = diff / max(abs(row["our_objective"]), 1e-300)
    row["ipopt_lower"] = bool(ip["ok"] and row["rel_diff"] > LOWER_REL and diff > LOWER_ABS)
    # the same question in our solution's basin: is our point a local optimum?
    iw = ipopt_solve(ocp, ours, warm=True)
    diff_w = row["our_objective"] - iw["objective"]
    row["ipopt_warm_ok"], row["ipopt_warm_objective"] = iw["ok"], iw["objective"]
    row["rel_diff_warm"] = diff_w / max(abs(row["our_objective"]), 1e-300)
    row["ipopt_warm_lower"] = bool(iw["ok"] and row["rel_diff_warm"] > LOWER_REL
                                   and diff_w > LOWER_ABS)
    if not args.no_fatrop:
        start = inst.get("initial_guess") or ours
        fa = fatrop_solve(Ocp(inst, composed=True), start, args.fatrop_tol, args.jit)
        row["fatrop_status"], row["fatrop_ok"] = fa["status"], fa["ok"]
        row["fatrop_objective"], row["fatrop_time_s"] = fa["objective"], fa["time_s"]
        row["fatrop_iterations"] = fa["iterations"]
    if sol["status"] in UNSOLVED:
        cold = cold_start(inst)
        row["zero_slack_ipopt_warm"] = zero_slack(ip)
        row["zero_slack_ipopt_cold"] = zero_slack(ipopt_solve(ocp, cold))
        hard = Ocp(inst, slack=False)
        row["feasible_hard_warm"] = ipopt_solve(hard, ours)["ok"]
        row["feasible_hard_cold"] = ipopt_solve(hard, cold)["ok"]
    return row


# ----------------------------------------------------------------------------- report


def median(v):
    return statistics.median(v) if v else math.nan


def timing_lines(what, rows):
    """Our solve time against FATROP's (and IPOPT's) on `rows` where FATROP converged."""
    fat = [r for r in rows if r.get("fatrop_ok") and r["our_time_s"] == r["our_time_s"]]
    if not fat:
        return []
    ratios = [r["our_time_s"] / r["fatrop_time_s"] for r in fat]
    return [
        f"time, {what} where FATROP converged ({len(fat)}): ours median "
        f"{1e3 * median([r['our_time_s'] for r in fat]):.3f} ms, FATROP median "
        f"{1e3 * median([r['fatrop_time_s'] for r in fat]):.3f} ms (median "
        f"{median([r['fatrop_iterations'] for r in fat]):.0f} iterations), IPOPT (from our "
        f"solution, interpreted) median {1e3 * median([r['ipopt_time_s'] for r in fat]):.3f} "
        f"ms; ours / FATROP per instance: median {median(ratios):.3f} (p10 "
        f"{np.percentile(ratios, 10):.3f}, p90 {np.percentile(ratios, 90):.3f}); ratio of the "
        f"medians {median([r['our_time_s'] for r in fat]) / median([r['fatrop_time_s'] for r in fat]):.3f}"
    ]


def summarize(rows, label):
    # converged: a converged SQP (status solved); an RTI step's "solved" is one QP
    conv = [r for r in rows if r["status"] == "solved" and r["mode"] == "sqp"]
    qp_solved = [r for r in rows if r["status"] == "solved" and r["mode"] == "rti"]
    lines = [f"== {label}: {len(rows)} instances, {len(conv)} converged (SQP, status solved)"
             + (f", {len(qp_solved)} RTI steps whose QP solved" if qp_solved else "")]
    worst_cost = max((r["cost_rel_err"] for r in rows), default=0.0)
    worst_def = max((r["defect_diff"] for r in rows), default=0.0)
    worst_raw = max((r["defect_max"] for r in conv), default=0.0)
    ok = worst_cost <= COST_CHECK_REL and (worst_def <= DEFECT_CHECK_ABS or math.isnan(worst_def))
    lines.append(
        f"model check {'PASSED' if ok else 'FAILED'}: recomputed cost vs exported cost, max "
        f"relative error {worst_cost:.2e} (limit {COST_CHECK_REL:g}); our states' dynamics "
        f"defects under this RK4 vs ours, max difference {worst_def:.2e} (limit "
        f"{DEFECT_CHECK_ABS:g}); largest defect itself on converged instances {worst_raw:.2e}"
    )
    bad = [r for r in rows if not r["ipopt_ok"]]
    lower_c = [r for r in conv if r["ipopt_lower"]]
    lower_a = [r for r in rows if r["ipopt_lower"]]
    lines.append(
        f"IPOPT (tol {IPOPT_TOL:g}) from our solution finds a lower objective by more than "
        f"{LOWER_REL:g} relative: {len(lower_c)} of {len(conv)} converged, {len(lower_a)} of "
        f"{len(rows)} in all ({len(bad)} IPOPT solves did not converge)"
    )

    if conv:
        rd = sorted(r["rel_diff"] for r in conv if r["ipopt_ok"])
        if rd:
            lines.append(
                f"  relative difference (ours - IPOPT) / ours on converged: min {rd[0]:.2e}, "
                f"median {median(rd):.2e}, max {rd[-1]:.2e}"
            )
    # each SQP case by name (an RTI step is one QP: lower costs there are expected)
    for r in (r for r in lower_a if r["mode"] == "sqp"):
        lines.append(
            f"  lower: {r['episode']} step {r['step']} ({r['status']}): ours {r['our_objective']:.9g},"
            f" IPOPT {r['ipopt_objective']:.9g}, rel {r['rel_diff']:.2e}; in our basin "
            f"(mu_init {WARM_MU_INIT:g}) {r['ipopt_warm_objective']:.9g}, rel "
            f"{r['rel_diff_warm']:.2e}"
        )
    lw_c = [r for r in conv if r["ipopt_warm_lower"]]
    bad_w = [r for r in rows if not r["ipopt_warm_ok"]]
    rdw = sorted(r["rel_diff_warm"] for r in conv if r["ipopt_warm_ok"])
    lines.append(
        f"IPOPT kept in our solution's basin (mu_init {WARM_MU_INIT:g}, bound_push "
        f"{WARM_BOUND_PUSH:g}) finds a lower objective by more than {LOWER_REL:g} relative: "
        f"{len(lw_c)} of {len(conv)} converged ({len(bad_w)} of {len(rows)} such solves did not "
        f"converge)" + (f"; relative difference on converged: min {rdw[0]:.2e}, median "
                         f"{median(rdw):.2e}, max {rdw[-1]:.2e}" if rdw else "")
    )
    for what, sub in (("converged instances", conv), ("RTI steps (one QP)", qp_solved)):
        lines += timing_lines(what, sub)
    fat_bad = [r for r in rows if "fatrop_ok" in r and not r["fatrop_ok"]]
    if "fatrop_ok" in (rows[0] if rows else {}):
        lines.append(f"FATROP did not converge on {len(fat_bad)} of {len(rows)} instances")
    uns = [r for r in rows if r["status"] in UNSOLVED]
    if uns:
        cnt = lambda key: sum(1 for r in uns if r[key])
        anyz = sum(1 for r in uns if r["zero_slack_ipopt_warm"] or r["zero_slack_ipopt_cold"]
                   or r["feasible_hard_warm"] or r["feasible_hard_cold"])
        lines.append(
            f"unsolved instances ({len(uns)}: {sum(1 for r in uns if r['status'] == 'solved_with_slack')}"
            f" solved_with_slack, {sum(1 for r in uns if r['status'] == 'iteration_limit')} "
            f"iteration_limit): a plan with zero slack (<= {ZERO_SLACK_M:g} m) found by IPOPT "
            f"with the penalty from our solution {cnt('zero_slack_ipopt_warm')}, from a cold "
            f"start {cnt('zero_slack_ipopt_cold')}; IPOPT with the slacks fixed to zero "
            f"converges (a feasible plan) from our solution {cnt('feasible_hard_warm')}, from a "
            f"cold start {cnt('feasible_hard_cold')}; by any of the four {anyz}"
        )
    return lines


COLUMNS = ["episode", "step", "status", "our_cost", "ipopt_cost", "our_objective",
           "ipopt_objective", "rel_diff", "ipopt_status", "ipopt_lower", "ipopt_warm_objective",
           "rel_diff_warm", "ipopt_warm_lower", "our_time_s", "fatrop_time_s",
           "fatrop_status", "ipopt_time_s", "cost_rel_err", "defect_diff", "defect_max",
           "zero_slack_ipopt_warm", "zero_slack_ipopt_cold", "feasible_hard_warm",
           "feasible_hard_cold"]


def report(rows, done):
    """Print the summary per episode (those not in `done`, already printed), per mode and in
    all."""
    names = []
    for r in rows:
        if r["episode"] not in names:
            names.append(r["episode"])
    for name in names:
        if name not in done:
            for line in summarize([r for r in rows if r["episode"] == name], name):
                print(line)
    for mode in ("sqp", "rti"):
        sub = [r for r in rows if r["mode"] == mode]
        if sub and len(names) > 1:
            for line in summarize(sub, f"all {mode} episodes"):
                print(line)
    for line in summarize(rows, "all episodes"):
        print(line)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("export", help="an OCP export file (bench planner / replay --export)")
    ap.add_argument("--table", help="write one tab-separated line per instance here")
    ap.add_argument("--json", help="write every instance's figures as JSON here")
    ap.add_argument("--no-fatrop", action="store_true", help="skip the FATROP timing")
    ap.add_argument("--fatrop-tol", type=float, default=FATROP_TOL_DEFAULT)
    ap.add_argument("--jit", action="store_true",
                    help="compile FATROP's NLP functions (CasADi jit with `cc -O2`, once per "
                         "instance shape) instead of CasADi's interpreted SX; IPOPT is always "
                         "interpreted (its times are not the comparison)")
    ap.add_argument("--episodes", help="only episodes whose name contains this")
    ap.add_argument("--rows", action="store_true",
                    help="EXPORT is a --json file of an earlier run: summarise it again")
    args = ap.parse_args(argv)
    with open(args.export) as fh:
        data = json.load(fh)
    args.table = args.table and os.path.abspath(args.table)
    args.json = args.json and os.path.abspath(args.json)
    if args.jit:
        os.chdir(jit_dir())
    if args.rows:
        report(data, [])
        return 0
    print(f"file {args.export}: schema {data['schema_version']}, {data['source']}")
    print(f"casadi {ca.__version__}, IPOPT tol {IPOPT_TOL:g}, FATROP tol {args.fatrop_tol:g}"
          f" (best of {FATROP_REPEATS}, {'compiled' if args.jit else 'interpreted'}), ours: "
          f"the exported solve_time_s")
    rows, done = [], []
    for ep in data["episodes"]:
        if args.episodes and args.episodes not in ep["name"]:
            continue
        for inst in ep["instances"]:
            inst.setdefault("schema_version", data["schema_version"])
        ep_rows = [resolve_instance(ep["name"], inst, args) for inst in ep["instances"]]
        for line in summarize(ep_rows, ep["name"]):
            print(line)
        sys.stdout.flush()
        rows += ep_rows
        done.append(ep["name"])
    report(rows, done)
    if args.table:
        with open(args.table, "w") as fh:
            fh.write("\t".join(COLUMNS) + "\n")
            for r in rows:
                fh.write("\t".join(str(r.get(c, "")) for c in COLUMNS) + "\n")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
