"""The DEM state: structure-of-arrays particle data, neighbour list, walls.

:class:`System` owns every array the kernels touch and nothing else; the
physics lives in ``step.py`` / ``contact.py``, the run loop in
``simulation.py``. A system is fully described by its arrays and three small
vectors (``prm`` parameters, ``sc`` float state, ``ic`` int state), which is
what a checkpoint stores: resuming from it is bit-identical to not stopping.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from . import step as K
from ._jit import specialised
from .contact import law_code
from .cells import affine_profile, build_half_list, build_half_list_le, carry_history, initial_capacity

#: names of the per-particle arrays, and their trailing shape
_PARTICLE_FIELDS = {
    "pos": (2,), "vel": (2,), "acc": (2,), "jerk": (2,), "vp": (2,), "force": (2,), "ref": (2,),
    "theta": (), "omega": (), "alpha": (), "alpha_dot": (), "wp": (), "torque": (),
    "rad": (), "inv_m": (), "inv_I": (), "mass": (), "ua": (),
}
#: from this many flowing grains on, the grains are renumbered in bands along y every ``REORDER_EVERY``
#: steps (``System.reorder``): measured at n = 1e5 (docs/dem.md, "Measured"), 98 ns per particle-step in
#: the order of a tiled steady state, 163 in a random order, 57 in bands; at n = 5000 the order makes
#: no difference beyond the noise, and below this size a run is not renumbered at all.
REORDER_MIN = 20000
#: steps between two renumberings (deterministic in the step index, so that a run does not depend on
#: where its chunks end): the grains' order decays by diffusion and shear over a strain of order 1,
#: thousands of steps at any I, and a renumbering costs about as much as two steps.
REORDER_EVERY = 4096

#: the arrays that make up the dynamical state (what a checkpoint must keep)
STATE_FIELDS = ("pos", "vel", "acc", "jerk", "theta", "omega", "alpha", "alpha_dot", "vp", "wp",
                "ref", "ua", "rad", "inv_m", "inv_I", "mass")


@dataclass(frozen=True)
class Features:
    """Compile-time switches of a scene (each combination is one compiled variant)."""

    integrator: int = K.VERLET
    friction: bool = True
    gravity: bool = False
    wall: int = K.WALL_PRESSURE  # step.WALL_*: NONE, DRIVEN, PRESSURE, LE (Lees-Edwards), LE_P
    clip: bool = False
    threads: int = 1  # > 1: the threaded force loop and Verlet sweeps (numba parallel)
    coulomb_total: bool = False  # the Coulomb cap on |N| (material.coulomb_normal = "total")

    @property
    def law(self) -> int:
        """The normal-force switches as the kernels' ``LAW`` integer (``contact.law_code``)."""
        return law_code(self.clip, self.coulomb_total)

    def to_array(self) -> np.ndarray:
        """The switches as integers, in field order (how a checkpoint stores them; switches added at the
        end take their defaults when an older checkpoint lacks them)."""
        return np.array([int(getattr(self, f.name)) for f in fields(self)])

    @classmethod
    def from_array(cls, a) -> "Features":
        names = fields(cls)
        if not 6 <= len(a) <= len(names):
            raise ValueError(f"features: {len(a)} values for {len(names)} switches")
        return cls(**{f.name: type(f.default)(int(v)) for f, v in zip(names, a)})


def _carve(N: int, fields: dict) -> dict:
    """All per-particle arrays carved from one block, each start staggered by a cache line.

    Separately allocated arrays that start at the same page offset compete
    for cache sets (DESIGN.md, performance notes); staggering avoids it.
    """
    sizes = {k: N * int(np.prod(s, dtype=int)) for k, s in fields.items()}
    pad = 8 * 9  # 9 cache lines of doubles, different for each array
    total = sum(sizes.values()) + pad * (len(fields) + 1)
    block = np.zeros(total, dtype=np.float64)
    out = {}
    off = 0
    for q, (k, s) in enumerate(fields.items()):
        off += 8 * (q % 7 + 1)
        arr = block[off: off + sizes[k]]
        out[k] = arr.reshape((N,) + s)
        off += sizes[k]
    return out


class System:
    """Particles, walls and the half neighbour list of one DEM cell.

    Parameters
    ----------
    pos, rad, mass : arrays ``(N, 2)``, ``(N,)``, ``(N,)``
        flowing grains first, then bottom-wall grains, then top-wall grains.
    n, nb, nt : numbers of flowing, bottom-wall and top-wall grains.
    prm : float parameter vector (``step.P_*``).
    features : :class:`Features`.
    """

    def __init__(self, pos, rad, mass, n, nb, nt, prm, features: Features, y_top=0.0):
        N = n + nb + nt
        self.n, self.nb, self.nt, self.N = int(n), int(nb), int(nt), int(N)
        self.features = features
        arrs = _carve(N, _PARTICLE_FIELDS)
        self.__dict__.update(arrs)
        self.pos[:] = pos
        self.rad[:] = rad
        self.mass[:] = mass
        self.inv_m[:n] = 1.0 / mass[:n]
        self.inv_I[:n] = 8.0 / (mass[:n] * (2.0 * rad[:n]) ** 2)  # I = m d^2 / 8
        self.prm = np.asarray(prm, dtype=np.float64).copy()
        self.sc = np.zeros(K.N_SC)
        self.ic = np.zeros(K.N_IC, dtype=np.int64)
        self.ic[K.I_N], self.ic[K.I_NB], self.ic[K.I_NT] = n, nb, nt
        self.sc[K.S_YW] = y_top
        self.wall_x0 = np.ascontiguousarray(pos[n + nb:, 0], dtype=np.float64).copy()
        self.cell_of = np.zeros(N, dtype=np.int32)
        self.order = np.zeros(N, dtype=np.int32)
        self.start = np.zeros(N + 1, dtype=np.int64)
        self.tmp_start = np.zeros(N + 1, dtype=np.int64)
        self.ids = np.arange(N, dtype=np.int64)
        self._alloc_list(initial_capacity(N))
        self.rebuild()
        self.refresh_forces()

    # ------------------------------------------------------------------ lists
    def _derived_pair_data(self):
        """Per-pair damping coefficients: derived from the list at each build."""
        K.pair_damping(self.start, self.nbr, self.inv_m, self.prm[K.P_ZF], self.n, self.zeta_k, self.own)

    def _alloc_list(self, cap: int, keep: int = 0):
        old = {k: getattr(self, k, None) for k in ("nbr", "delta", "zeta_k", "own")}
        self.nbr = np.zeros(cap, dtype=np.int32)
        self.own = np.zeros(cap, dtype=np.int32)  # derived (pair_damping), not state
        self.ck = np.zeros(cap, dtype=np.int32)  # scratch of the force loop
        T = max(int(self.features.threads), 1)
        cs = cap if T > 1 else 1  # the spill buffers of the threaded force loop
        self.psj = np.zeros((T, cs), dtype=np.int32)
        self.psf = np.zeros((T, cs, 3))
        self.pbounds = np.zeros(T + 1, dtype=np.int64)
        self.pred = np.zeros(4 * T)
        self.delta = np.zeros(cap)
        self.zeta_k = np.zeros(cap)
        self.tmp_nbr = np.zeros(cap, dtype=np.int32)
        self.tmp_delta = np.zeros(cap)
        if keep and old["nbr"] is not None:
            for k, a in old.items():
                getattr(self, k)[:keep] = a[:keep]

    @property
    def npairs(self) -> int:
        return int(self.ic[K.I_NPAIR])

    @property
    def lees_edwards(self) -> bool:
        """The Lees-Edwards cell (``features.wall`` ``WALL_LE`` or ``WALL_LE_P``)."""
        return self.features.wall in (K.WALL_LE, K.WALL_LE_P)

    def rebuild(self):
        """Rebuild the half list now, carrying the tangential history over."""
        L, skin = self.prm[K.P_L], self.prm[K.P_SKIN]
        while True:
            if self.lees_edwards:
                k = build_half_list_le(self.pos, self.rad, self.n, L, self.sc[K.S_YW], self.sc[K.S_XW], skin,
                                       self.tmp_start, self.tmp_nbr, self.cell_of, self.order)
                if k == -1:
                    raise ValueError(f"Lees-Edwards cell of height {self.sc[K.S_YW]:.4g} d: fewer than three rows "
                                     "of neighbour cells (2 R_max + skin each)")
            else:
                k = build_half_list(self.pos, self.rad, self.n, self.N, L, skin, self.tmp_start,
                                    self.tmp_nbr, self.cell_of, self.order)
            if k >= 0 and k <= 0.8 * self.nbr.size:
                break
            self._alloc_list(int(1.5 * max(-k, k, self.nbr.size)), keep=self.npairs)
        carry_history(self.start, self.nbr, self.delta, self.tmp_start, self.tmp_nbr, self.tmp_delta, self.n)
        self.start[:] = self.tmp_start
        self.nbr[:k] = self.tmp_nbr[:k]
        self.delta[:k] = self.tmp_delta[:k]
        self.ref[:] = self.pos
        if self.lees_edwards:
            K.le_reference(self.pos, self.rad, self.n, skin, self.ua, self.sc)
        else:
            self.sc[K.S_GROW], self.sc[K.S_UB] = affine_profile(self.pos, self.vel, self.rad, self.n, self.nb,
                                                                 self.N, skin, self.ua)
        self.ic[K.I_SB] = self.ic[K.I_STEP]
        self.ic[K.I_NPAIR] = k
        self._derived_pair_data()

    def refresh_forces(self):
        """Forces and accelerations of the current state (start-up, after edits)."""
        f = self.features
        self.vp[:] = self.vel
        self.wp[:] = self.omega
        self._kernel()(*self._flags(), -1, *self._kernel_args())
        n = self.n
        self.acc[:n] = self.force[:n] * self.inv_m[:n, None]
        if f.gravity:
            self.acc[:n] += self.prm[[K.P_GX, K.P_GY]]
        self.alpha[:n] = self.torque[:n] * self.inv_I[:n] if f.friction else 0.0
        self.jerk[:] = 0.0
        self.alpha_dot[:] = 0.0

    # ------------------------------------------------------------- ordering
    def reorder(self):
        """Renumber the flowing grains in bands along y, each band in x order, and rebuild the list.

        Bands are ``2 R_max + skin`` thick (one row of list cells): a grain's partners then lie in its own
        band and the two next to it, at indices that advance with its own along the force loop (three
        streams through memory, which the hardware prefetches; a Morton order of the same cells was
        slower, 86-93 against 57 ns per particle-step at n = 1e5). Every per-grain array is permuted in
        place (references to them stay valid), ``ids`` follows the grains (``ids[i]`` is grain ``i``'s
        number at the start of the run), the tangential history is carried over (it is symmetric in the
        two grains of a pair), and the list is rebuilt. The dynamics is the same up to the order of the
        force sums (rounding) and the extra list build (tests/dem/test_reorder.py)."""
        n, N = self.n, self.N
        cut = 2.0 * float(self.rad[:N].max()) + self.prm[K.P_SKIN]
        x, y = self.pos[:n, 0], self.pos[:n, 1]
        perm = np.lexsort((x, np.floor((y - y.min()) / cut)))
        if np.array_equal(perm, np.arange(n)):
            return
        full = np.concatenate([perm, np.arange(n, N)])
        inv = np.empty(N, dtype=np.int64)
        inv[full] = np.arange(N)
        for name in _PARTICLE_FIELDS:
            a = getattr(self, name)
            a[:] = a[full]
        self.ids[:] = self.ids[full]
        # the old list in the new numbering, each pair owned by its lower index
        k = self.npairs
        own = inv[np.repeat(np.arange(n), np.diff(self.start[:n + 1]))]
        par = inv[self.nbr[:k]]
        lo, hi = np.minimum(own, par), np.maximum(own, par)
        o = np.argsort(lo, kind="stable")
        self.start[:] = np.searchsorted(lo[o], np.arange(N + 1))
        self.nbr[:k] = hi[o]
        self.delta[:k] = self.delta[:k][o]
        self.rebuild()

    # --------------------------------------------------------------- stepping
    def _flags(self) -> tuple:
        """The compile-time switches of ``step.run_chunk``."""
        f = self.features
        threaded = int(f.threads) > 1
        return (f.integrator, f.friction, f.gravity, f.wall, f.law, threaded, self.n >= K.FLAT_MIN)

    def _kernel_args(self) -> tuple:
        """The arrays of ``step.run_chunk`` after ``nsteps`` (looked up at each call: ``_alloc_list``
        replaces the list arrays)."""
        return (self.pos, self.vel, self.acc, self.jerk, self.theta, self.omega,
                self.alpha, self.alpha_dot, self.vp, self.wp, self.force, self.torque,
                self.rad, self.inv_m, self.inv_I, self.wall_x0,
                self.ref, self.ua, self.start, self.nbr, self.own, self.ck, self.delta, self.zeta_k, self.tmp_start,
                self.tmp_nbr, self.tmp_delta, self.cell_of, self.order,
                self.pbounds, self.psj, self.psf, self.pred, self.prm, self.sc, self.ic)

    def _kernel(self):
        """This system's compiled ``step.run_chunk`` variant (compiled, or loaded from the disk cache, once)."""
        flags = self._flags()
        return specialised(K.run_chunk, flags, flags + (0,) + self._kernel_args())

    def advance(self, nsteps: int) -> int:
        """Advance exactly ``nsteps`` steps; return the last status (OK or a guard code).

        From ``REORDER_MIN`` flowing grains on, the grains are renumbered (``reorder``) before the steps
        whose index is a multiple of ``REORDER_EVERY``."""
        target = int(self.ic[K.I_STEP]) + int(nsteps)
        status = K.OK
        sort = self.n >= REORDER_MIN
        kernel = self._kernel()
        flags = self._flags()
        while self.ic[K.I_STEP] < target:
            step = int(self.ic[K.I_STEP])
            left = target - step
            if sort:
                if step % REORDER_EVERY == 0:
                    self.reorder()
                left = min(left, REORDER_EVERY - step % REORDER_EVERY)
            status = kernel(*flags, left, *self._kernel_args())
            if status == K.LIST_FULL:
                self._alloc_list(int(self.nbr.size * 1.5), keep=self.npairs)
                continue
            if status != K.OK:
                return status
        return status

    # ------------------------------------------------------------ quantities
    @property
    def time(self) -> float:
        return float(self.sc[K.S_T])

    @property
    def steps(self) -> int:
        return int(self.ic[K.I_STEP])

    @property
    def y_top(self) -> float:
        return float(self.sc[K.S_YW])

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy of the flowing grains."""
        n = self.n
        m = self.mass[:n]
        e = 0.5 * np.sum(m * np.sum(self.vel[:n] ** 2, axis=1))
        if self.features.friction:
            e += 0.5 * np.sum(self.omega[:n] ** 2 / self.inv_I[:n])
        return float(e)

    def reset_wall_sums(self):
        for k in (K.S_FXT, K.S_FYT, K.S_FXB, K.S_FYB, K.S_NSUM, K.S_HSUM, K.S_KSUM):
            self.sc[k] = 0.0

    def wall_means(self) -> dict:
        """Time-averaged forces on the walls since the last reset."""
        ns = max(self.sc[K.S_NSUM], 1.0)
        return {"Fx_top": self.sc[K.S_FXT] / ns, "Fy_top": self.sc[K.S_FYT] / ns,
                "Fx_bot": self.sc[K.S_FXB] / ns, "Fy_bot": self.sc[K.S_FYB] / ns,
                "y_top": self.sc[K.S_HSUM] / ns if self.sc[K.S_HSUM] else self.y_top}

    def le_pressure_gain(self) -> float:
        """The gain ``g`` of the Lees-Edwards height control ``dLy/dt = (F_y - P L) / g``: MODEL.md's ``g_p``
        (``drive.gp sqrt(m k_n)``), raised to ``2 dt K`` if the cell is so flat that the explicit step of the
        affine mode would not be monotone (``dt K / g > 1/2``); ``K = -dF_y/dLy`` is the affine stiffness
        averaged since ``reset_wall_sums`` (docs/dem.md, "Pressure control and its gain")."""
        stiffness = self.sc[K.S_KSUM] / max(self.sc[K.S_NSUM], 1.0)
        return float(max(self.prm[K.P_GP], 2.0 * self.prm[K.P_DT] * stiffness))

    def remap_height(self, height: float, stages: int = 100, steps_per_stage: int = 200):
        """Bring the Lees-Edwards cell to ``height`` by ``stages`` equal affine remaps of y (grains, list
        references, ``V`` so that ``gamma_dot`` is kept), each followed by ``steps_per_stage`` steps for the
        contacts to relax (a remap of ``|f - 1|`` changes overlaps by about ``|f - 1| d``). Returns the last
        ``advance`` status."""
        if not self.lees_edwards:
            raise ValueError("remap_height: only the Lees-Edwards cell has a free height")
        f = (height / self.sc[K.S_YW]) ** (1.0 / stages)
        status = K.OK
        for q in range(stages):
            n = self.n
            self.pos[:n, 1] *= f
            self.ref[:n, 1] *= f
            self.sc[K.S_V] *= f
            self.sc[K.S_YW] = height if q == stages - 1 else self.sc[K.S_YW] * f
            self.rebuild()
            status = self.advance(steps_per_stage)
            if status not in (K.OK, K.LIST_FULL):
                return status
        return status

    # ------------------------------------------------------------- checkpoint
    def state_arrays(self) -> dict:
        """Everything needed to continue bit-identically (see ``from_state``)."""
        d = {k: getattr(self, k).copy() for k in STATE_FIELDS}
        k = self.npairs
        d.update(start=self.start.copy(), nbr=self.nbr[:k].copy(), delta=self.delta[:k].copy(),
                 prm=self.prm.copy(), sc=self.sc.copy(), ic=self.ic.copy(), wall_x0=self.wall_x0.copy(),
                 features=self.features.to_array(), ids=self.ids.copy())
        return d

    @classmethod
    def from_state(cls, d: dict) -> "System":
        """The system of ``state_arrays``; a ValueError if the arrays do not have this code's layout."""
        self = cls.__new__(cls)
        self.prm = np.array(d["prm"], dtype=np.float64)
        self.sc = np.array(d["sc"], dtype=np.float64)
        self.ic = np.array(d["ic"], dtype=np.int64)
        for name, a, size in (("prm", self.prm, K.N_PRM), ("sc", self.sc, K.N_SC), ("ic", self.ic, K.N_IC)):
            if a.shape != (size,):
                raise ValueError(f"{name} has shape {a.shape}, this code's has ({size},)")
        n, nb, nt = int(self.ic[K.I_N]), int(self.ic[K.I_NB]), int(self.ic[K.I_NT])
        self.n, self.nb, self.nt, self.N = n, nb, nt, n + nb + nt
        self.features = Features.from_array(d["features"])
        self.__dict__.update(_carve(self.N, _PARTICLE_FIELDS))
        for k in STATE_FIELDS:
            getattr(self, k)[:] = d[k]
        self.wall_x0 = np.array(d["wall_x0"], dtype=np.float64)
        self.cell_of = np.zeros(self.N, dtype=np.int32)
        self.order = np.zeros(self.N, dtype=np.int32)
        self.start = np.array(d["start"], dtype=np.int64)
        self.tmp_start = np.zeros(self.N + 1, dtype=np.int64)
        self.ids = np.array(d["ids"], dtype=np.int64) if "ids" in d else np.arange(self.N, dtype=np.int64)
        k = len(d["nbr"])
        self._alloc_list(max(initial_capacity(self.N), int(k / 0.6) + 1))
        self.nbr[:k] = d["nbr"]
        self.delta[:k] = d["delta"]
        self._derived_pair_data()
        return self

    def variant(self, **changes) -> "System":
        """A copy of this system (same state and neighbour list) compiled with some features changed,
        e.g. ``s.variant(threads=2)`` or ``s.variant(friction=False)`` (``dataclasses.replace``)."""
        d = self.state_arrays()
        d["features"] = replace(self.features, **changes).to_array()
        return System.from_state(d)
