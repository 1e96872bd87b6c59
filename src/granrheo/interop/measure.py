"""Another code's run measured with our estimators (``granrheo measure DUMPS... --scene SCENE.toml``).

The frames (``granrheo.interop.frames``) are observed as our run observes its samples
(``granrheo.dem.observers.sample`` for the grains, ``observers.sample_forces`` for the recorded contact
forces), on the slabs and the central region our run would use (``measure.exclude``, ``measure.bin_width``
of the scene), and summarised by the same functions (``granrheo.dem.summary``): summary.json,
profiles.npz, fabric.npz, timeseries.npz (and particles.vtu, the last frame) have the keys and error bars
of ``granrheo run``. The velocity fluctuations are taken about the mean velocity profile of all frames
(or the reference profiles a frame carries, ``u_ref``, ``w_ref``).

Every frame is taken as part of the steady averaging (leave out a transient with ``skip``). Without
contact forces, contacts are found from the overlaps (``Z``), and what needs forces is left out and
named in the summary's ``notes``: the contact stress and everything built on it (``P``, ``S``,
``sigma_*``, ``mu_eff``, the kinetic fractions, the fabric's force distributions), ``Z_sliding`` and
``M``; ``I`` is then ``gamma_dot sqrt(m / P_wall)`` (or ``drive.P`` without wall forces).
"""

from __future__ import annotations

import math
import sys
import time as _time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .. import units
from ..config import ConfigError
from .frames import Frame, FrameSource, read_walls

#: summary keys that need the contact forces
FORCE_KEYS = ("P", "S", "sigma_xx", "sigma_yy", "sigma_xy", "mu_eff", "sigma_xx_over_sigma_yy",
              "kinetic_pressure_fraction", "kinetic_shear_fraction", "Z_sliding", "M", "f_T",
              "mu_eff_normal_part", "mu_eff_tangential_part", "mu_eff_normal_part_exact",
              "mu_eff_tangential_part_exact")


def _scene(scene, sets):
    from ..dem.scene import Scene, load_scene, scene_from_dict

    if isinstance(scene, (str, Path)):
        return load_scene(scene, list(sets))
    if isinstance(scene, dict):
        return scene_from_dict(scene, overrides=list(sets))
    if isinstance(scene, Scene):
        return scene_from_dict(scene.to_dict(), overrides=list(sets)) if sets else scene
    raise TypeError("scene must be a scene file, a parsed scene table (dict) or a Scene")


class _Grains:
    """One frame in our layout: flowing grains first, then bottom wall, then top wall."""

    def __init__(self, fr: Frame, rho: float, L: float):
        order = np.argsort(fr.kind, kind="stable")
        self.kind = fr.kind[order]
        self.n = int(np.sum(self.kind == 0))
        self.nb = int(np.sum(self.kind == 1))
        self.N = len(order)
        self.pos = np.ascontiguousarray(fr.pos[order])
        self.pos[:, 0] = np.mod(self.pos[:, 0], L)
        self.vel = np.ascontiguousarray(fr.vel[order])
        self.omega = np.ascontiguousarray(fr.omega[order])
        self.rad = np.ascontiguousarray(fr.rad[order])
        self.mass = rho * math.pi * self.rad**2
        self.inv_m = np.where(self.kind == 0, 1.0 / self.mass, 0.0)
        self.ly = float(fr.extra.get("ly", 0.0))   # the Lees-Edwards cell: height, image offset, image velocity
        self.off = float(fr.extra.get("off", 0.0))
        self.vle = float(fr.extra.get("vle", 0.0))
        self.pairs = None
        if fr.pairs is not None:
            inv = np.empty(self.N, dtype=np.int64)
            inv[order] = np.arange(self.N)
            self.pairs = np.ascontiguousarray(inv[fr.pairs])
            self.force = np.ascontiguousarray(fr.force, dtype=float)
            self.sliding = (np.ascontiguousarray(fr.sliding, dtype=np.int64) if fr.sliding is not None
                            else np.full(len(self.pairs), -1, dtype=np.int64))

    @property
    def top(self):
        return self.kind == 2

    def y_top(self) -> float:
        return float(self.pos[self.top, 1].mean()) if self.top.any() else math.nan

    def kinetic_energy(self, friction: bool) -> float:
        f = self.kind == 0
        m = self.mass[f]
        e = 0.5 * np.sum(m * np.sum(self.vel[f] ** 2, axis=1))
        if friction:
            e += 0.5 * np.sum(m * (2 * self.rad[f]) ** 2 / 8.0 * self.omega[f] ** 2)
        return float(e)

    def overlap_pairs(self, L: float) -> np.ndarray:
        """Pairs of overlapping disks (x periodic), walls included but no wall-wall pairs."""
        from scipy.spatial import cKDTree

        cut = 2.0 * float(self.rad.max())
        pos, owner = self.pos, np.arange(self.N)
        if self.ly > 0:  # the Lees-Edwards cell: the grains near the top also one period down, shifted by -off
            near = np.flatnonzero(pos[:, 1] > self.ly - cut)
            img = pos[near] - (self.off, self.ly)
            img[:, 0] = np.mod(img[:, 0], L)
            pos, owner = np.concatenate([pos, img]), np.concatenate([owner, near])
        y = pos[:, 1] - pos[:, 1].min()
        span = float(y.max()) + 2.0 * cut + 1.0
        tree = cKDTree(np.column_stack([pos[:, 0], y]), boxsize=[L, 2.0 * span])
        p = tree.query_pairs(cut, output_type="ndarray")
        if len(p) == 0:
            return np.zeros((0, 2), dtype=np.int64)
        dx = pos[p[:, 1], 0] - pos[p[:, 0], 0]
        dx -= L * np.round(dx / L)
        dy = pos[p[:, 1], 1] - pos[p[:, 0], 1]
        p = p[np.hypot(dx, dy) < self.rad[owner[p[:, 0]]] + self.rad[owner[p[:, 1]]]]
        p = owner[p]
        p = p[((self.kind[p[:, 0]] == 0) | (self.kind[p[:, 1]] == 0)) & (p[:, 0] != p[:, 1])]
        return np.unique(np.sort(p, axis=1), axis=0).astype(np.int64)


class MeasuredRun:
    """The frames of another code's run, in the shape ``granrheo.dem.summary`` reads from a Simulation
    (``scene``, ``samples``, ``bins``, ``state``, ``sys``, ``n``, ``H``, ``wall_time``, ``out``).

    ``frames``: a list of Frames or a ``FrameSource`` (read one frame at a time): they are iterated once, or
    twice when they carry no reference profiles of the fluctuations (the first pass takes the mean velocity
    profile), and never held together; memory is one frame plus the per-frame sums of the observation
    (``samples``: ``nb x 16 + 19`` numbers per frame and the fabric's bins)."""

    def __init__(self, scene, frames, walls: np.ndarray | None = None, out=None):
        from ..dem.simulation import Samples

        self.scene = scene
        self.out = Path(out) if out is not None else None
        self.frames = frames
        self.samples = Samples()
        self.wall_time = 0.0
        self.notes = []
        rho = units.grain_density(scene.grains.polydispersity)
        self._grains = lambda fr: _Grains(fr, rho, scene.geometry.L)
        first = next(iter(frames), None)
        if first is None:
            raise ConfigError("no frames to measure")
        g0 = self._grains(first)
        if g0.n == 0:
            raise ConfigError("the frames hold no flowing grains (kind 0, LAMMPS type 1)")
        if scene.lees_edwards and not g0.ly > 0:
            raise ConfigError("geometry.walls = 'lees-edwards': the frames need the cell (a LAMMPS triclinic box, "
                              "tilt xy the image offset; or 'ly' and 'off' in npz frames)")
        self.state = SimpleNamespace(bin_factor=1, stop_reason="", V=0.0, gd_est=0.0, strain_avg=0.0,
                                     strain_tr=0.0, steady=True, bins=None)
        self._setup_bins(g0, first)
        self._walls = walls
        self._observe_all(first)

    # ------------------------------------------------------------ geometry
    @property
    def bins(self):
        return self.state.bins

    def _height(self, g: _Grains) -> float:
        """The frame's height: the Lees-Edwards cell's ``ly``, else the top wall's mean y (NaN without one)."""
        return g.ly if g.ly > 0 else g.y_top()

    def _setup_bins(self, g: _Grains, fr: Frame):
        sc, st = self.scene, self.state
        if "bins" in fr.extra:
            y0, bw, nb = fr.extra["bins"]
            st.bins = [float(y0), float(bw), int(nb)]
            st.bin_factor = max(int(round(sc.measure.bin_width / bw)), 1)
            return
        cg = sc.measure.cg_width
        st.bin_factor = min(max(int(math.ceil(4.0 * sc.measure.bin_width / cg - 1e-9)), 1), 8) if cg > 0 else 1
        bw = sc.measure.bin_width / st.bin_factor
        H = self._height(g)
        ymax = 1.25 * H + 2.0 if math.isfinite(H) else 1.3 * float(g.pos[: g.n, 1].max()) + 2.0
        st.bins = [0.0, bw, int(math.ceil(ymax / bw))]

    def _central_slab(self, g: _Grains) -> tuple[float, float]:
        if g.ly > 0:  # the whole Lees-Edwards cell, as our run
            return 0.0, g.ly
        ex = self.scene.measure.exclude
        H = g.y_top()
        if math.isfinite(H):
            return 0.5 + ex, H - 0.5 - ex
        return 0.5 + ex, float(np.percentile(g.pos[: g.n, 1], 99)) - ex

    # ------------------------------------------------------------ observation
    def _sums(self, g: _Grains, ya, yb, u_ref, w_ref, with_contacts: bool):
        from ..dem import observers as O
        from ..dem.contact import law_code

        sc = self.scene
        y0, bw, nb = self.state.bins
        nphi = sc.measure.fabric_bins
        prof, cen, fab = O.empty_buffers(nb, nphi)
        m = sc.material
        L = sc.geometry.L
        none = np.zeros(g.N + 1, dtype=np.int64)
        O.sample(g.pos, g.vel, g.omega, g.rad, g.mass, g.inv_m, none, np.zeros(0, np.int32), np.zeros(0), g.n,
                 g.N, L, sc.kn, m.kt_over_kn * sc.kn, 0.0, m.mu, m.mu > 0, y0, bw, nb, ya, yb, u_ref,
                 w_ref, nphi, prof, cen, fab, 0, g.ly, g.off, g.vle)
        if with_contacts:
            law = law_code(m.clip_attractive, m.coulomb_normal == "total")
            if g.pairs is not None:
                pairs, force, slide = g.pairs, g.force, g.sliding
            else:
                pairs = g.overlap_pairs(L)
                force = np.zeros((len(pairs), 2))
                slide = np.zeros(len(pairs), dtype=np.int64)
            pi, pj = np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])
            O.sample_forces(g.pos, g.rad, g.n, L, pi, pj, force, slide, sc.kn, m.mu, law, y0, bw, nb, ya, yb,
                            nphi, prof, cen, fab, float(g.ly), float(g.off))
        return prof, cen, fab

    def _references(self):
        """The mean velocity and rotation profiles of all frames (reference of the fluctuations): a first pass."""
        from ..dem import observers as O

        nb = self.state.bins[2]
        acc = np.zeros((nb, O.NF))
        for fr in (self.frames.grains() if hasattr(self.frames, "grains") else self.frames):
            prof, _, _ = self._sums(self._grains(fr), 0.0, 0.0, np.zeros(nb), np.zeros(nb), False)
            acc += prof
        m, c = acc[:, O.F_M], acc[:, O.F_COUNT]
        u = np.where(m > 0, acc[:, O.F_MVX] / np.where(m > 0, m, 1.0), 0.0)
        w = np.where(c > 0, acc[:, O.F_W] / np.where(c > 0, c, 1.0), 0.0)
        return u, w

    def _wall_row(self, step):
        if self._walls is None or step < 0:
            return None
        k = np.searchsorted(self._walls[:, 0], step)
        if k < len(self._walls) and int(self._walls[k, 0]) == step:
            return self._walls[k]
        return None

    def _wall_forces(self, g: _Grains, step, cen):
        """(Fx_top, Fy_top, Fx_bot, Fy_bot): the grains' forces on the walls, from the wall file (averaged
        over the interval before the frame), else from the frame's pair forces, else NaN. In the Lees-Edwards
        cell (no walls) ``Fy_top = L sigma_yy`` of the frame (contact plus kinetic, over the cell: what our
        height control acts on, ``step._le_stress_and_height``) and ``Fx_top`` NaN."""
        from ..dem import observers as O

        row = self._wall_row(step)
        if row is not None:
            return tuple(float(v) for v in row[3:7])
        if g.pairs is None:
            return (math.nan,) * 4
        if g.ly > 0:
            return (math.nan, (cen[O.C_CYY] + cen[O.C_KYY]) / g.ly, 0.0, 0.0)
        out = []
        for kind in (2, 1):
            on_i = g.kind[g.pairs[:, 0]] == kind  # force on the wall grain = - force it exerts
            on_j = g.kind[g.pairs[:, 1]] == kind
            f = g.force[on_j].sum(axis=0) - g.force[on_i].sum(axis=0)
            out += [float(f[0]), float(f[1])]
        return tuple(out)

    def _observe_all(self, first: Frame):
        sc, smp = self.scene, self.samples
        have_refs = "u_ref" in first.extra and "w_ref" in first.extra
        if not have_refs:
            u_ref, w_ref = self._references()
        L = sc.geometry.L
        friction = sc.material.mu > 0
        Vs, steps = [], []
        self.forces, self.time_from_index, self.n_frames = False, False, 0
        last = None
        for fr in self.frames:
            g = self._grains(fr)
            if have_refs:
                if "u_ref" not in fr.extra:
                    raise ConfigError(f"frame at t = {fr.time:g}: no u_ref, w_ref where the first frame has them")
                u_ref, w_ref = fr.extra["u_ref"], fr.extra["w_ref"]
            self.n_frames += 1
            self.forces |= g.pairs is not None
            self.time_from_index |= bool(fr.extra.get("time_from_index"))
            steps.append(fr.step)
            ya, yb = self._central_slab(g)
            prof, cen, fab = self._sums(g, ya, yb, u_ref, w_ref, True)
            smp.cen.append(cen)
            smp.slab.append(np.array([ya, yb]))
            smp.prof.append(prof)
            if sc.measure.fabric:
                smp.fab.append(fab)
            fxt, fyt, fxb, fyb = self._wall_forces(g, fr.step, cen)
            if g.ly > 0:
                V = g.vle
            else:
                V = float(g.vel[g.top, 0].mean()) if g.top.any() else 0.0
            Vs.append(V)
            H_raw = self._height(g)
            if not math.isfinite(H_raw):
                H_raw = float(np.percentile(g.pos[: g.n, 1], 99))
            row = self._wall_row(fr.step)
            # the height averaged over the interval, as the forces
            H = float(row[2]) if row is not None and (g.top.any() or g.ly > 0) else H_raw
            smp.add_ts(t=fr.time, H=H, H_raw=H_raw, P_wall=fyt / L, P_bottom=-fyb / L,
                       mu_wall=(-fxt / fyt) if fyt > 0 else math.nan,
                       mu_bottom=(fxb / -fyb) if fyb < 0 else math.nan, E_kin=g.kinetic_energy(friction), V=V,
                       phase=2)
            last = g
        self.state.V = float(np.mean(Vs))
        self._H = float(np.mean(smp.ts["H"]))
        t = np.asarray(smp.ts["t"])
        self.sys = SimpleNamespace(steps=int(steps[-1] - steps[0]) if steps[0] >= 0 else self.n_frames,
                                   n=last.n, nb=last.nb, N=last.N, time=float(t[-1]), ic=np.zeros(8, np.int64),
                                   pos=last.pos, vel=last.vel, omega=last.omega, rad=last.rad,
                                   features=SimpleNamespace(threads=sc.run.threads))
        if sc.geometry.walls in ("shear", "lees-edwards") and self._H > 0:
            self.state.gd_est = self.state.V / self._H

    @property
    def n(self) -> int:
        return self.sys.n

    @property
    def H(self) -> float:
        return self._H

    # ------------------------------------------------------------ summary
    def summary(self, sources=()) -> dict:
        from ..dem import summary as S
        from ..stats import estimate

        if self.n_frames < 2 and (self.scene.has_top_wall or self.scene.lees_edwards):
            raise ConfigError(f"{self.n_frames} frame: the averages and their errors need at least two frames")
        out = S.summarize(self)
        left = []
        if not self.forces:
            left = [k for k in FORCE_KEYS if k in out]
            for k in left:
                out[k] = math.nan
                if k + "_err" in out:
                    out[k + "_err"] = math.nan
            # the inertial number with the wall pressure (or the imposed one)
            Pw = out.get("P_wall")
            P_ref = Pw if Pw is not None and math.isfinite(Pw) and Pw > 0 else self.scene.drive.P
            if "gamma_dot" in out:
                out["I"] = out["gamma_dot"] * math.sqrt(1.0 / P_ref)
                out["I_err"] = out["gamma_dot_err"] * math.sqrt(1.0 / P_ref)
            src = "P_wall" if P_ref is Pw else "drive.P"
            self.notes.append(f"no contact forces in the frames: left out {', '.join(left)} (set to NaN); Z "
                              f"from the overlaps; I = gamma_dot sqrt(m / {src})")
        if "P_wall" in out and not math.isfinite(out["P_wall"]):
            self.notes.append("no wall forces (walls file or pair forces): P_wall and mu_wall are NaN")
        t = np.asarray(self.samples.ts["t"])
        if self.time_from_index:
            self.notes.append("VTU frames without a 'time' field: their times are the frame indices (the "
                              "strain and the time series are in frames, not time units)")
        self.notes.append(f"measured by granrheo measure from {self.n_frames} frames (t = {t[0]:.6g} to "
                          f"{t[-1]:.6g}), all taken as steady (the source's transient must be left out)")
        out["notes"] = "; ".join(x for x in [out.get("notes", "")] + self.notes if x)
        out["source"] = {"files": [str(p) for p in sources], "frames": self.n_frames,
                         "contact_forces": bool(self.forces), "left_out": left}
        out["wall_time_s"] = 0.0
        out["particle_steps_per_s"] = 0.0
        if "E_kin_per_grain" not in out:
            out["E_kin_per_grain"] = float(estimate(np.asarray(self.samples.ts["E_kin"]) / max(self.n, 1)).mean)
        return out


def _add_to_sweep(sweep: Path, out: Path, summary: dict) -> Path:
    """Add (or replace) the point in ``sweep/sweep.json`` (``run_dir`` relative to the sweep), in order of I."""
    import json

    from ..io import write_json

    path = sweep / "sweep.json"
    pts = json.loads(path.read_text()) if path.exists() else []
    try:
        rel = str(out.resolve().relative_to(sweep.resolve()))
    except ValueError:
        rel = str(out.resolve())
    pts = [p for p in pts if p.get("run_dir") != rel] + [dict(summary, run_dir=rel)]
    pts.sort(key=lambda p: (p.get("I") is None or not math.isfinite(p.get("I", math.nan)), p.get("I") or 0.0))
    sweep.mkdir(parents=True, exist_ok=True)
    write_json(path, pts)
    return path


def measure_frames(paths, scene, out=None, walls=None, sets=(), skip: float = 0.0, sweep=None) -> dict:
    """Measure another code's frames (``paths``: LAMMPS dumps, npz or VTU frames, a deck's walls.txt) of a
    run of ``scene`` (a file, table or Scene; ``sets`` as ``--set``) and write summary.json, profiles.npz,
    fabric.npz, timeseries.npz (and particles.vtu) to ``out``; ``walls``: a deck's walls.txt; ``skip``: the
    time at the start left out; ``sweep``: also add the point to ``SWEEP/sweep.json`` (for ``granrheo fit``).
    Returns the summary; ``notes`` says what could not be measured."""
    from ..dem import summary as S

    sc = _scene(scene, sets)
    t0 = _time.perf_counter()
    paths = [Path(p) for p in paths]
    frames = FrameSource(paths, dt=sc.dt, skip=skip)
    wall_rows = read_walls(Path(walls)) if walls is not None else frames.walls
    run = MeasuredRun(sc, frames, wall_rows, out)
    result = run.summary(sources=paths + ([Path(walls)] if walls else []))
    result["measure_time_s"] = float(_time.perf_counter() - t0)
    if out is not None:
        S.write_outputs(run, result)
        if sweep is not None:
            _add_to_sweep(Path(sweep), Path(out), result)
    if not run.forces:
        print(f"granrheo measure: {run.notes[0]}", file=sys.stderr)
    return result
