#!/usr/bin/env python3
"""CasADi set-ups on the MPC problems that `cargo bench -p ogr-sim --bench mpc -- --write FILE`
records (closed-loop problems of lane-keeping episodes in dense traffic), scored exactly as
the Rust table scores its own plans (ogr_sim::bench::mpc_table::score_plan): the nonlinear
predicted cost of the plan and its largest limit violation. Run it through
scripts/mpc_casadi.sh, which installs CasADi into a venv under target/.

Each set-up solves one episode's problems in order with its own shifted previous plan as
the warm start, as the Rust replay does, on the same single-shooting formulation with move
blocking:

  minimise ½ Σ_k (e_kᵀ Q_k e_k + u_kᵀ R u_k + Δu_kᵀ S Δu_k)   (Q_{N-1} = terminal · Q)
  subject to the kinematic bicycle (explicit Euler), input boxes, |Δu| ≤ rate · dt.

Set-ups: rti-qpoases (one Gauss-Newton SQP step per problem, the QP by qpOASES: the same
scheme as the Rust MPC), gn-sqp-qpoases (Gauss-Newton SQP to convergence), sqpmethod-qpoases
(CasADi's nlpsol SQP, exact Hessian), ipopt (nlpsol, exact Hessian), opti-ipopt
(the Opti stack rebuilt for every problem, as a script would write it; `--opti-limit`
problems only).
"""

import argparse
import math
import sys
import time

import casadi as ca
import numpy as np


def read_problems(path):
    """The problem file of ProblemSet::to_text."""
    with open(path) as f:
        lines = f.read().splitlines()
    if not lines or lines[0].strip() != "# ogr-sim MPC problems v1":
        sys.exit(f"{path}: not an ogr-sim MPC problem file")
    h = lines[1].split()
    horizon, dt = int(h[1]), float(h[3])
    c = [float(v) for v in lines[2].split()[1:]]
    lm = [float(v) for v in lines[3].split()[1:]]
    cfg = dict(
        N=horizon, dt=dt, q=np.array(c[0:4]), terminal=c[4], r=np.array(c[5:7]),
        s=np.array(c[7:9]), wheelbase=lm[0], lo=np.array([lm[1], -lm[3]]),
        hi=np.array([lm[2], lm[3]]), rate=np.array([lm[4] * dt, lm[5] * dt]),
    )
    episodes, cur = [], None
    for ln, line in enumerate(lines[4:], start=5):
        f = line.split()
        if f[0] == "episode":
            cur = dict(name=f"{f[1]} {f[2]} seed {f[3]}", problems=[])
            episodes.append(cur)
            continue
        v = np.array([float(t) for t in f])
        if len(v) != 6 + 4 * horizon:
            sys.exit(f"{path}:{ln}: {len(v)} numbers, expected {6 + 4 * horizon}")
        cur["problems"].append((v[0:4], v[4:6], v[6:].reshape(horizon, 4)))
    return cfg, episodes


def blocks(N, moves):
    """The control move of each stage (Mpc's move blocking)."""
    bl = N // moves
    return [min(k // bl, moves - 1) for k in range(N)]


def unwrap_reference(x0, ref):
    """Reference headings shifted by whole turns to lie within π of the state's heading, so
    a plain difference equals the wrapped one used by the Rust cost."""
    ref = ref.copy()
    ref[:, 2] += 2 * math.pi * np.round((x0[2] - ref[:, 2]) / (2 * math.pi))
    return ref


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def score(cfg, x0, u_prev, ref, plan):
    """score_plan of mpc_table.rs: (cost, violation as a fraction of the per-step rate)."""
    x = x0.copy()
    cost, viol, prev, N = 0.0, 0.0, u_prev, cfg["N"]
    for k in range(N):
        u = plan[k]
        x = np.array([
            x[0] + cfg["dt"] * x[3] * math.cos(x[2]),
            x[1] + cfg["dt"] * x[3] * math.sin(x[2]),
            x[2] + cfg["dt"] * x[3] * math.tan(u[1]) / cfg["wheelbase"],
            x[3] + cfg["dt"] * u[0],
        ])
        r = ref[min(k, len(ref) - 1)]
        f = cfg["terminal"] if k + 1 == N else 1.0
        e = np.array([x[0] - r[0], x[1] - r[1], wrap(x[2] - r[2]), x[3] - r[3]])
        cost += float(np.sum(cfg["q"] * f * e * e))
        du = u - prev
        cost += float(np.sum(cfg["r"] * u * u + cfg["s"] * du * du))
        over = np.maximum.reduce([np.abs(du) - cfg["rate"], u - cfg["hi"], cfg["lo"] - u])
        viol = max(viol, float(np.max(over / cfg["rate"])))
        prev = u
    return 0.5 * cost, max(viol, 0.0)


class Formulation:
    """Single shooting over the moves: residuals F(U; p) with ½‖F‖² the cost, linear
    constraints g(U; p) (rates), p = (x0, u_prev, reference)."""

    def __init__(self, cfg, moves, sym=ca.SX):
        N, dt, L = cfg["N"], cfg["dt"], cfg["wheelbase"]
        self.cfg, self.moves, self.block = cfg, moves, blocks(N, moves)
        U = sym.sym("U", 2 * moves)
        p = sym.sym("p", 6 + 4 * N)
        x = p[0:4]
        prev = p[4:6]
        res, g = [], []
        for k in range(N):
            b = self.block[k]
            u = U[2 * b:2 * b + 2]
            x = ca.vertcat(
                x[0] + dt * x[3] * ca.cos(x[2]),
                x[1] + dt * x[3] * ca.sin(x[2]),
                x[2] + dt * x[3] * ca.tan(u[1]) / L,
                x[3] + dt * u[0],
            )
            r = p[6 + 4 * k:10 + 4 * k]
            f = cfg["terminal"] if k + 1 == N else 1.0
            for s in range(4):
                res.append(math.sqrt(cfg["q"][s] * f) * (x[s] - r[s]))
            for c in range(2):
                res.append(math.sqrt(cfg["r"][c]) * u[c])
                res.append(math.sqrt(cfg["s"][c]) * (u[c] - prev[c]))
            prev = u
        for b in range(moves):
            before = p[4:6] if b == 0 else U[2 * b - 2:2 * b]
            g.append(U[2 * b:2 * b + 2] - before)
        self.U, self.p = U, p
        self.F = ca.vertcat(*res)
        self.g = ca.vertcat(*g)
        self.f = 0.5 * ca.sumsqr(self.F)
        self.lbx = np.tile(cfg["lo"], moves)
        self.ubx = np.tile(cfg["hi"], moves)
        self.lbg = -np.tile(cfg["rate"], moves)
        self.ubg = np.tile(cfg["rate"], moves)

    def param(self, x0, u_prev, ref):
        return np.concatenate([x0, u_prev, ref.reshape(-1)])

    def plan(self, U):
        U = np.asarray(U).reshape(-1)
        return np.array([U[2 * b:2 * b + 2] for b in self.block])

    def shifted(self, U, u_prev):
        """The previous solution shifted by one stage and re-blocked (the warm start)."""
        if U is None:
            return np.tile(u_prev, self.moves)
        stages = self.plan(U)
        stages = np.vstack([stages[1:], stages[-1:]])
        out = np.zeros(2 * self.moves)
        for b in range(self.moves):
            k = self.block.index(b)
            out[2 * b:2 * b + 2] = stages[k]
        return np.clip(out, self.lbx, self.ubx)


class GaussNewton:
    """Gauss-Newton SQP with qpOASES: H = JᵀJ, g = JᵀF, bounds shifted by the iterate (a
    warm start that breaks a rate limit is pulled back inside by the first QP)."""

    def __init__(self, form, max_steps):
        self.form, self.max_steps = form, max_steps
        J = ca.jacobian(form.F, form.U)
        G = ca.jacobian(form.g, form.U)
        self.eval = ca.Function("gn", [form.U, form.p], [form.F, J, form.g, G])
        n = 2 * form.moves
        Hs = ca.Sparsity.dense(n, n)
        As = ca.Sparsity.dense(form.g.shape[0], n)
        self.qp = ca.conic("qp", "qpoases", {"h": Hs, "a": As},
                           {"printLevel": "none", "error_on_fail": False})

    def solve(self, U, p):
        f = self.form
        for _ in range(self.max_steps):
            F, J, g, G = (np.array(v) for v in self.eval(U, p))
            H = J.T @ J
            grad = (J.T @ F).reshape(-1)
            g = g.reshape(-1)
            sol = self.qp(h=H, g=grad, a=G, lbx=f.lbx - U, ubx=f.ubx - U,
                          lba=f.lbg - g, uba=f.ubg - g)
            if not self.qp.stats()["success"]:
                return None
            d = np.array(sol["x"]).reshape(-1)
            U = U + d
            if np.max(np.abs(d)) < 1e-8:
                break
        return U


class Nlp:
    """CasADi's nlpsol over the formulation, built once and called per problem."""

    def __init__(self, form, solver):
        opts = {"print_time": False, "record_time": True}
        if solver == "ipopt":
            opts.update({"ipopt.print_level": 0, "ipopt.sb": "yes"})
        else:
            opts.update({"qpsol": "qpoases", "print_header": False, "print_iteration": False,
                         "print_status": False,
                         "qpsol_options": {"printLevel": "none", "error_on_fail": False}})
        self.form = form
        self.s = ca.nlpsol("nlp", solver, {"x": form.U, "p": form.p, "f": form.f, "g": form.g}, opts)

    def solve(self, U, p):
        f = self.form
        sol = self.s(x0=U, p=p, lbx=f.lbx, ubx=f.ubx, lbg=f.lbg, ubg=f.ubg)
        st = self.s.stats()
        self.last_internal = st.get("t_wall_total", float("nan"))
        if not st["success"]:
            return None
        return np.array(sol["x"]).reshape(-1)


def opti_solve(cfg, moves, x0, u_prev, ref, warm):
    """The Opti/MX style: the problem is written and built anew for every call."""
    N, dt, L = cfg["N"], cfg["dt"], cfg["wheelbase"]
    blk = blocks(N, moves)
    opti = ca.Opti()
    U = opti.variable(2, moves)
    x = ca.MX(x0)
    cost, prev = 0, ca.MX(u_prev)
    for k in range(N):
        u = U[:, blk[k]]
        x = ca.vertcat(x[0] + dt * x[3] * ca.cos(x[2]), x[1] + dt * x[3] * ca.sin(x[2]),
                       x[2] + dt * x[3] * ca.tan(u[1]) / L, x[3] + dt * u[0])
        f = cfg["terminal"] if k + 1 == N else 1.0
        e = x - ref[k]
        cost += ca.sumsqr(ca.sqrt(cfg["q"] * f) * e) + ca.sumsqr(ca.sqrt(cfg["r"]) * u)
        cost += ca.sumsqr(ca.sqrt(cfg["s"]) * (u - prev))
        prev = u
    opti.minimize(0.5 * cost)
    for b in range(moves):
        before = ca.MX(u_prev) if b == 0 else U[:, b - 1]
        opti.subject_to(opti.bounded(-cfg["rate"], U[:, b] - before, cfg["rate"]))
        opti.subject_to(opti.bounded(cfg["lo"], U[:, b], cfg["hi"]))
    opti.set_initial(U, warm.reshape(moves, 2).T)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    try:
        sol = opti.solve()
    except RuntimeError:
        return None
    return np.array(sol.value(U)).T.reshape(-1)


def run(cfg, episodes, name, moves, solve, limit=None):
    """Solves the episodes in order (own warm start) and returns per-problem rows."""
    form = Formulation(cfg, moves)
    times, cpu, internal, scores, fails, done = [], [], [], [], 0, 0
    for ep in episodes:
        U = None
        for x0, u_prev, ref in ep["problems"]:
            if limit is not None and done >= limit:
                return times, cpu, internal, scores, fails
            ref = unwrap_reference(x0, ref)
            warm = form.shifted(U, u_prev)
            p = form.param(x0, u_prev, ref)
            t0, c0 = time.perf_counter(), time.thread_time()
            out = solve(form, warm, p, x0, u_prev, ref)
            cpu.append(time.thread_time() - c0)
            times.append(time.perf_counter() - t0)
            internal.append(getattr(solve, "internal", lambda: float("nan"))())
            done += 1
            if out is None:
                fails += 1
                U = None
                scores.append(score(cfg, x0, u_prev, ref, form.plan(warm)))
                continue
            U = out
            scores.append(score(cfg, x0, u_prev, ref, form.plan(U)))
    return times, cpu, internal, scores, fails


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("problems")
    ap.add_argument("--moves", default="20", help="comma-separated control moves")
    ap.add_argument("--setups", default="rti-qpoases,gn-sqp-qpoases,sqpmethod-qpoases,ipopt,opti-ipopt")
    ap.add_argument("--limit", type=int, default=None, help="problems per set-up")
    ap.add_argument("--opti-limit", type=int, default=200)
    args = ap.parse_args()
    cfg, episodes = read_problems(args.problems)
    total = sum(len(e["problems"]) for e in episodes)
    print(f"{total} problems from {len(episodes)} episodes; CasADi {ca.__version__}; "
          f"load {open('/proc/loadavg').read().split()[:3]}")
    cache = {}

    def setup(name, moves):
        if name in ("rti-qpoases", "gn-sqp-qpoases"):
            def f(form, warm, p, *_):
                key = (name, moves)
                if key not in cache:
                    cache[key] = GaussNewton(form, 1 if name == "rti-qpoases" else 20)
                return cache[key].solve(warm, p)
        elif name in ("sqpmethod-qpoases", "ipopt"):
            def f(form, warm, p, *_):
                key = (name, moves)
                if key not in cache:
                    cache[key] = Nlp(form, "sqpmethod" if name.startswith("sqp") else "ipopt")
                return cache[key].solve(warm, p)
            f.internal = lambda: cache[(name, moves)].last_internal
        elif name == "opti-ipopt":
            def f(form, warm, p, x0, u_prev, ref):
                return opti_solve(cfg, moves, x0, u_prev, ref, warm)
        else:
            sys.exit(f"unknown set-up {name}")
        return f

    print("\n| set-up | moves | solves | failures | CPU ms avg / p50 / p99 / max | wall ms avg / p50 | CasADi's own t_wall_total ms avg / p50 | mean cost | violation max |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for moves in [int(m) for m in args.moves.split(",")]:
        for name in args.setups.split(","):
            limit = args.opti_limit if name == "opti-ipopt" else args.limit
            f = setup(name, moves)
            # Build (and JIT-free first call) outside the timing: one throwaway problem.
            x0, u_prev, ref = episodes[0]["problems"][0]
            form = Formulation(cfg, moves)
            f(form, form.shifted(None, u_prev), form.param(x0, u_prev, unwrap_reference(x0, ref)),
              x0, u_prev, ref)
            times, cpu, internal, scores, fails = run(cfg, episodes, name, moves, f, limit)
            t, c, i = (np.array(v) * 1e3 for v in (times, cpu, internal))
            cost = np.mean([s[0] for s in scores])
            viol = max(s[1] for s in scores)
            own = (f"{np.mean(i):.3f} / {np.percentile(i, 50):.3f}" if np.isfinite(i).all()
                   else "n/a")
            print(f"| casadi {name} | {moves} | {len(times)} | {fails} | "
                  f"{c.mean():.3f} / {np.percentile(c, 50):.3f} / {np.percentile(c, 99):.3f} / "
                  f"{c.max():.3f} | {t.mean():.3f} / {np.percentile(t, 50):.3f} | {own} | "
                  f"{cost:.6f} | {viol:.1e} |", flush=True)
    print(f"\nload {open('/proc/loadavg').read().split()[:3]}")


if __name__ == "__main__":
    main()
