#!/usr/bin/env python3
"""Where a one-thread time step spends its time: each part timed alone on a saved steady state.

On a state of ``engine_ab.py prepare`` (``n<N>.npz``), in one process, CPU time (``time.process_time``),
medians of ``--repeats`` timings of ``--calls`` calls each, in ns per flowing grain per step:

* ``step``: ``System.advance`` of ``--steps`` steps (what the benchmarks time), and its rebuild count;
* ``forces``: the step's force loop alone (the loop over owners below ``step.FLAT_MIN``, the blocked loop
  from it on), on a copy of the state (the tangential history restored before every call);
* ``verlet``: the fused kick and drift sweep of every step;
* ``walls``: zeroing the wall grains' forces and the two wall sums (``_total_force``);
* ``rebuild``: a list build with everything a step does with it (history carried over, copies, the
  affine profile, ``pair_damping``), per call and amortised over the measured steps between rebuilds;
* ``chunk``: a call of the compiled step with ``nsteps = 0`` (argument passing, the end-of-chunk
  guards) and the two end sweeps of a chunk, amortised over ``--chunk`` steps (a sampling interval);
* ``observe``: ``observers.observe`` (profiles, central averages, fabric) per call, and amortised over the
  steps of one sampling interval at ``run.samples_per_strain = 40`` and the state's shear rate.

The remainder ``step - sum of parts`` is what the parts do not account for (the pressure control,
the loop and call overheads of the step body, cache effects between the parts).

    python benchmarks/engine_profile.py --state /tmp/states/n1000.npz [--calls 300] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

from granrheo.dem import observers as O
from granrheo.dem import step as K
from granrheo.dem._jit import FASTMATH
from granrheo.dem.cells import affine_profile, build_half_list, carry_history
from granrheo.dem.system import System

_NO_LE = (0.0, 0.0, 0.0, 0.0)


@njit(fastmath=FASTMATH, error_model="numpy", boundscheck=False)
def _owner(reps, d0, pos, vp, wp, rad, zeta_k, start, nbr, delta, force, torque, kn, kt, mu, dt, L, n, top0):
    h = 0.0
    for _ in range(reps):
        delta[:] = d0
        h += K._owner_loop_forces_cell(True, 0, K.WALL_PRESSURE, False, 0, n, pos, vp, wp, rad, zeta_k, start, nbr,
                                       delta, force, torque, kn, kt, mu, dt, L, 1.0 / L, _NO_LE, top0, 0, nbr,
                                       force)[2]
    return h


@njit(fastmath=FASTMATH, error_model="numpy", boundscheck=False)
def _block(reps, d0, pos, vp, wp, rad, zeta_k, start, nbr, own, ck, w, delta, force, torque, kn, kt, mu, dt, L, n,
           top0):
    h = 0.0
    for _ in range(reps):
        delta[:] = d0
        h += K._block_forces_cell(True, 0, K.WALL_PRESSURE, False, 0, n, pos, vp, wp, rad, zeta_k, start, nbr, own,
                                  ck, w, delta, force, torque, kn, kt, mu, dt, L, 1.0 / L, _NO_LE, top0, 0, ck,
                                  force)[2]
    return h


@njit(fastmath=FASTMATH, error_model="numpy", boundscheck=False)
def _restore(reps, d0, delta):
    for _ in range(reps):
        delta[:] = d0


@njit(fastmath=False, error_model="numpy", boundscheck=False)
def _sweep(reps, n, pos, vel, acc, theta, omega, alpha, vp, wp, force, torque, inv_m, inv_I, ref, ua, tsb, dt, L):
    a = 0.0
    for _ in range(reps):
        a += K.verlet_pass(True, False, K.WALL_PRESSURE, True, True, n, pos, vel, acc, theta, omega, alpha, vp, wp,
                           force, torque, inv_m, inv_I, ref, ua, tsb, 0.0, 0.0, dt, L, _NO_LE)
    return a


@njit(fastmath=FASTMATH, error_model="numpy", boundscheck=False)
def _walls(reps, force, torque, n, N, top0):
    s = 0.0
    for _ in range(reps):
        for i in range(n, N):
            force[i, 0] = 0.0
            force[i, 1] = 0.0
            torque[i] = 0.0
        a, b = K._total_force(force, n, top0)
        c, d = K._total_force(force, top0, N)
        s += a + b + c + d
    return s


def _rebuild(s, tmp):
    """What the step does at a list rebuild (``run_chunk``, step 3), on copies of the list arrays."""
    p = s.prm
    start, nbr, delta, zeta_k, own = tmp
    k = build_half_list(s.pos, s.rad, s.n, s.N, p[K.P_L], p[K.P_SKIN], s.tmp_start, s.tmp_nbr, s.cell_of, s.order)
    carry_history(start, nbr, delta, s.tmp_start, s.tmp_nbr, s.tmp_delta, s.n)
    K.pair_damping(s.tmp_start, s.tmp_nbr, s.inv_m, p[K.P_ZF], s.n, zeta_k, own)
    affine_profile(s.pos, s.vel, s.rad, s.n, s.nb, s.N, p[K.P_SKIN], s.ua.copy())
    return k


def timed(fn, calls, repeats, inner=False):
    """Median, min, max seconds per call of ``fn`` (``inner``: ``fn(calls)`` loops itself, inside numba, so
    that the cost of calling a compiled function from Python is not counted)."""
    fn(1) if inner else fn()
    out = []
    for _ in range(repeats):
        c = time.process_time()
        if inner:
            fn(calls)
        else:
            for _ in range(calls):
                fn()
        out.append((time.process_time() - c) / calls)
    return statistics.median(out), min(out), max(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--state", required=True)
    ap.add_argument("--calls", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--chunk", type=int, default=0, help="steps per chunk (default: one sampling interval)")
    args = ap.parse_args()

    d = dict(np.load(args.state))
    s = System.from_state(d)
    s.advance(50)
    n, N, top0 = s.n, s.N, s.n + s.nb
    p = s.prm
    kn, kt, mu, dt, L = p[K.P_KN], p[K.P_KT], p[K.P_MU], p[K.P_DT], p[K.P_L]
    res = {}

    # whole step
    nreb0 = int(s.ic[K.I_NREB])
    step_t = []
    for _ in range(args.repeats):
        c = time.process_time()
        s.advance(args.steps)
        step_t.append((time.process_time() - c) / args.steps)
    nreb = (int(s.ic[K.I_NREB]) - nreb0) / (args.repeats * args.steps)
    res["step"] = (statistics.median(step_t), min(step_t), max(step_t))

    # force loop on a copy
    d0 = s.delta.copy()
    delta = s.delta.copy()
    force = np.zeros_like(s.force)
    torque = np.zeros_like(s.torque)
    if n >= K.FLAT_MIN:
        w = np.zeros(K.N_ROWS * K.BLOCK)

        def forces(reps):
            _block(reps, d0, s.pos, s.vp, s.wp, s.rad, s.zeta_k, s.start, s.nbr, s.own, s.ck, w, delta, force, torque,
                   kn, kt, mu, dt, L, n, top0)
    else:
        def forces(reps):
            _owner(reps, d0, s.pos, s.vp, s.wp, s.rad, s.zeta_k, s.start, s.nbr, delta, force, torque, kn, kt, mu, dt,
                   L, n, top0)
    res["forces"] = timed(forces, args.calls, args.repeats, True)
    dcopy = timed(lambda reps: _restore(reps, d0, delta), args.calls, args.repeats, True)
    res["forces"] = tuple(v - dcopy[0] for v in res["forces"])

    # Verlet sweep, on copies
    c2 = {k: getattr(s, k).copy() for k in ("pos", "vel", "acc", "theta", "omega", "alpha", "vp", "wp", "force",
                                               "torque", "ref", "ua")}
    tsb = 100 * dt
    res["verlet"] = timed(lambda r: _sweep(r, n, c2["pos"], c2["vel"], c2["acc"], c2["theta"], c2["omega"], c2["alpha"],
                                         c2["vp"], c2["wp"], c2["force"], c2["torque"], s.inv_m, s.inv_I, c2["ref"],
                                         c2["ua"], tsb, dt, L), args.calls, args.repeats, True)
    res["walls"] = timed(lambda r: _walls(r, c2["force"], c2["torque"], n, N, top0), args.calls, args.repeats, True)

    # list rebuild with its upkeep
    tmp = (s.start.copy(), s.nbr.copy(), s.delta.copy(), s.zeta_k.copy(), s.own.copy())
    reb = timed(lambda: _rebuild(s, tmp), max(args.calls // 10, 5), args.repeats)
    res["rebuild"] = tuple(v * nreb for v in reb)

    # chunk overhead: a compiled call with nsteps = 0, plus the two end sweeps
    sim_rate = abs(s.sc[K.S_V]) / max(s.y_top, 1.0)
    nsps = args.chunk or max(1, int(round(1.0 / (40.0 * sim_rate * dt))))
    kernel, flags = s._kernel(), s._flags()
    call0 = timed(lambda: kernel(*flags, 0, *s._kernel_args()), args.calls, args.repeats)
    res["chunk"] = tuple((v + 2 * res["verlet"][0]) / nsps for v in call0)

    # observers at the presets' sampling rate
    H = s.y_top
    nb = int(H) + 1
    obs = timed(lambda: O.observe(s, 0.0, 1.0, nb, 5.5, H - 5.5, np.zeros(nb), np.zeros(nb), 18),
                max(args.calls // 10, 5), args.repeats)
    res["observe"] = tuple(v / nsps for v in obs)

    ns = 1e9 / n
    parts = ("forces", "verlet", "walls", "rebuild", "chunk", "observe")
    print(f"profile n={n} pairs_per_grain={s.npairs / n:.3f} rebuild_every={1 / max(nreb, 1e-12):.0f} "
          f"steps_per_sample={nsps} rebuild_call_us={reb[0] * 1e6:.1f} observe_call_us={obs[0] * 1e6:.1f} "
          f"chunk_call_us={call0[0] * 1e6:.2f}")
    for k in ("step",) + parts:
        m, lo, hi = res[k]
        print(f"  {k:8s} {m * ns:7.2f} ns/grain [{lo * ns:.2f}-{hi * ns:.2f}]")
    rest = res["step"][0] - sum(res[k][0] for k in parts if k != "observe")
    print(f"  {'rest':8s} {rest * ns:7.2f} ns/grain (step - forces - verlet - walls - rebuild - chunk)")


if __name__ == "__main__":
    main()
