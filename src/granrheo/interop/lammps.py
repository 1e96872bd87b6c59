"""LAMMPS decks of our scenes (``granrheo export lammps SCENE.toml --out DIR``).

The deck is the closest LAMMPS model of MODEL.md (LAMMPS 20220106, Debian's ``lammps`` package;
docs/lammps.md): ``atom_style sphere`` disks in ``dimension 2``, ``pair_style granular`` with
a Hookean normal spring ``k_n``, Tsuji damping whose input gives restitution ``e`` for every pair
mass (``tsuji_input``), a linear tangential spring ``k_t`` with history and Coulomb friction ``mu``,
``fix nve/sphere disc`` (moment of inertia ``m d^2 / 8``); walls are our wall grains, the bottom one
frozen, the top one a rigid body (``fix rigid``) moving at ``V`` and pushed by ``P L`` when the scene
controls the pressure. The packing is the one our engine prepares (``prepared_simulation``), with its
velocities. ``in.granrheo`` starts with a header listing every difference from our model
(``differences``); ``data.granrheo`` holds the grains; ``scene.toml`` is the resolved scene that
``granrheo measure`` needs to measure the dumps the deck writes (``grains.dump``, ``pairs.dump``,
``walls.txt``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import units
from ..config import ConfigError

#: Tsuji et al.'s polynomial in LAMMPS's ``damping tsuji`` (pair_granular.cpp): the input ``x`` becomes
#: the damping prefactor ``alpha(x)`` of ``F_damp = alpha sqrt(m_ij k_n) dh/dt`` (Hookean normal force)
TSUJI_POLY = (1.2728, -4.2783, 11.087, -22.348, 27.467, -18.022, 4.8218)

#: file names of a deck and of what it writes
INPUT, DATA, SCENE = "in.granrheo", "data.granrheo", "scene.toml"
GRAINS_DUMP, PAIRS_DUMP, WALLS = "grains.dump", "pairs.dump", "walls.txt"

#: the columns of the pair dump the deck writes: the two atom ids, then the normal (fx, fy) and the
#: tangential (p1, p2) force on the first atom (``compute pair/local fx fy p1 p2`` of ``pair granular``)
PAIR_COLUMNS = ("patom1", "patom2", "fx", "fy", "p1", "p2")


def tsuji_alpha(x: float) -> float:
    """LAMMPS's damping prefactor ``alpha`` of the Tsuji input ``x``."""
    return sum(c * x**k for k, c in enumerate(TSUJI_POLY))


def tsuji_input(e: float) -> float:
    """The ``damping tsuji`` input of ``pair_coeff ... hooke k_n X`` that gives restitution ``e``: the root in
    ``[0, 1]`` of ``alpha(X) = units.damping_factor(e)`` (bisection; ``alpha`` decreases from 1.2728 to 0
    there). ConfigError for ``e`` below 0.085, whose damping the polynomial cannot reach."""
    target = units.damping_factor(e)
    lo, hi = 0.0, 1.0
    if target > tsuji_alpha(lo):
        raise ConfigError(f"material.e = {e:g}: LAMMPS's tsuji damping reaches restitutions down to about 0.085 "
                          f"(damping factor {tsuji_alpha(lo):.4f}; this e needs {target:.4f}); use material.e >= "
                          "0.09 for a LAMMPS deck")
    if target <= 0.0:
        return 1.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if tsuji_alpha(mid) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def differences(scene, tile: int = 1) -> list[str]:
    """Every way the deck's model departs from our engine running ``scene`` (the header of ``in.granrheo``)."""
    m, d = scene.material, scene.drive
    out = []
    if scene.lees_edwards:
        out += le_differences(scene, tile)
    if m.mu > 0 and m.coulomb_normal == "elastic":
        out.append("Coulomb cap: LAMMPS applies |T| <= mu |N| to the total normal force (elastic plus viscous); "
                   "this scene caps on the elastic part k_n h (run ours with material.coulomb_normal = "
                   "\"total\" to match)")
    if scene.pressure_controlled and d.wall == "viscous":
        out.append("top wall: LAMMPS moves it as a rigid body (mass of its grains) pushed by P L, "
                   "M d2H/dt2 = (P_w - P) L; this scene uses the viscous law dH/dt = (P_w - P) L / g_p "
                   "(run ours with drive.wall = \"inertial\" to match); the steady <P_w> = P is the same")
    if scene.pressure_controlled and d.wall == "inertial" and d.wall_mass > 0:
        out.append(f"top wall mass: LAMMPS's rigid wall has the mass of its grains, not drive.wall_mass = "
                   f"{d.wall_mass:g}")
    out.append("velocities of the damping force: LAMMPS's velocity Verlet evaluates forces with the half-step "
               "velocities v(t + dt/2), ours with the predicted full-step velocities (the restitution of one "
               "collision differs by up to the discretisation error, a few per cent at tau_c/50; the time step "
               "is the same)")
    if not m.clip_attractive:
        out.append("attractive normal force: allowed in both (no limit_damping), as in this scene")
    if m.mu > 0:
        out.append("tangential history: LAMMPS keeps a vector rotated into the tangent plane each step (the same "
                   "as our scalar in 2D, to rounding)")
    out.append("steady state: LAMMPS shears for a fixed time ttrans before the averaging tavg (variables); ours "
               "waits for a steady state (run.transient_strain is the minimum)")
    if d.I_control == "central":
        out.append("drive.I_control = central: the deck drives the nominal V = I sqrt(P/m) H (no adjustment)")
    out.append("measurement: the deck only dumps grains, pair forces and wall forces; granrheo measure applies "
               "our estimators to them")
    return out


def le_differences(scene, tile: int = 1) -> list[str]:
    """How the deck's Lees-Edwards cell departs from ours (``differences``; docs/dem.md "Lees-Edwards cell")."""
    out = ["Lees-Edwards cell: a triclinic periodic box (boundary p p p) sheared by fix deform xy vel V remap v "
           "flip yes: the tilt xy is our image offset (the image one period up at x + xy in both), a grain "
           "crossing y gets v_x -+ V as ours; LAMMPS flips the box at |xy| = L/2 (xy -> xy -+ L, the same "
           "lattice of images), we wrap the offset into [0, L)",
           "imposed rate: LAMMPS keeps the tilt velocity V = gamma_dot Ly of the prepared cell, so gamma_dot = "
           "V / Ly(t) follows the height's fluctuations; ours keeps gamma_dot = V / Ly exact (V rescaled with Ly)"]
    if scene.drive.pressure_control:
        out.append("height control: our law dLy/dt = (sigma_yy - P) L / g (g: our gain of the prepared cell) "
                   + ("times the tile, " if tile > 1 else "") +
                   "integrated by the deck from the running mean of LAMMPS's P_yy (virial plus sum m v_y^2 over "
                   "the cell, our sigma_yy) and applied by fix deform y with remap v: the y positions are not "
                   "remapped affinely as ours are (the cell's height changes by its fluctuations only, about "
                   "0.2 %); the images get no v_y shift, as ours")
    else:
        out.append("fixed height: the box keeps the prepared Ly (constant volume), as ours")
    return out


def prepared_simulation(scene):
    """Our run of ``scene`` at the end of its preparation (the packing compacted under the walls, the
    top wall at ``V`` and the grains on the linear velocity profile): the start of the deck."""
    from ..dem.simulation import Simulation

    sim = Simulation(scene, None, quiet=True)
    sim.run_until("transient")
    return sim


def _rate(sim) -> float:
    """The shear rate that converts the scene's strains into times: V / H, or the engine's estimate."""
    sc = sim.scene
    if sc.lees_edwards:
        from ..dem import step as K

        return float(sim.sys.sc[K.S_V]) / float(sim.sys.sc[K.S_YW])
    if sc.geometry.walls == "shear" and sim.state.V > 0:
        return sim.state.V / max(sim.H, 1e-9)
    return max(float(sim.state.gd_est), 1e-9)


def _tiled(pos, parts, L, tile):
    """``pos`` of the grains of each part (lists of index arrays) repeated ``tile`` times along x."""
    out = []
    for idx in parts:
        for k in range(tile):
            p = pos[idx].copy()
            p[:, 0] += k * L
            out.append(p)
    return np.concatenate(out) if out else np.zeros((0, 2))


def le_cell(sim) -> tuple[float, float]:
    """``(Ly, xy)`` of a prepared Lees-Edwards run: the cell height and the image offset as LAMMPS's tilt
    ``xy`` in ``[-L/2, L/2)`` (the image one period up sits at ``x + xy`` in both codes, ``cells.le_image``)."""
    from ..dem import step as K

    L = sim.scene.geometry.L
    Ly, off = float(sim.sys.sc[K.S_YW]), float(sim.sys.sc[K.S_XW])
    return Ly, off - L * math.floor(off / L + 0.5)


def write_data(path: Path, sim, tile: int = 1) -> dict:
    """The LAMMPS data file (atom_style sphere) of ``sim``'s state: flowing grains type 1, bottom wall
    type 2, top wall type 3, each part repeated ``tile`` times along x. Returns the counts and the box."""
    s = sim.sys
    n, nb, nt = s.n, s.nb, s.nt
    L = sim.scene.geometry.L
    parts = [np.arange(0, n), np.arange(n, n + nb), np.arange(n + nb, n + nb + nt)]
    types = np.concatenate([np.full(len(p) * tile, t + 1) for t, p in enumerate(parts)])
    pos = _tiled(s.pos, parts, L, tile)
    idx = np.concatenate([np.tile(p, tile) for p in parts]).astype(int)
    rad, vel, omega = s.rad[idx], s.vel[idx].copy(), s.omega[idx]
    # the walls' rigid velocities: the state's wall grains carry the velocity of the last step, which the
    # end of the preparation changed to the target V
    vel[types == 2] = 0.0
    vel[types == 3] = (sim.state.V, 0.0)
    rho = units.grain_density(sim.scene.grains.polydispersity)
    dmax = 1.0 + sim.scene.grains.polydispersity
    tilt = ""
    if sim.scene.lees_edwards:  # the periodic cell [0, L) x [0, Ly), the image one period up at x + offset
        Ly, off = le_cell(sim)
        ylo, yhi = 0.0, Ly
        pos[:, 1] = np.mod(pos[:, 1], Ly)
        tilt = f"{off:.17g} 0 0 xy xz yz\n"
    else:
        ylo = float(min(pos[:, 1].min(), 0.0) - dmax)
        yhi = float(pos[:, 1].max() + dmax + max(10.0, 0.5 * pos[:, 1].max()))
    N = len(types)
    with open(path, "w") as f:
        f.write(f"granrheo {sim.scene.name}: prepared packing ({n * tile} flowing, {nb * tile} bottom wall, "
                f"{nt * tile} top wall grains)\n\n")
        f.write(f"{N} atoms\n3 atom types\n\n")
        f.write(f"0 {L * tile:.17g} xlo xhi\n{ylo:.17g} {yhi:.17g} ylo yhi\n-0.5 0.5 zlo zhi\n{tilt}\n")
        f.write("Atoms # sphere\n\n")
        # id type diameter density x y z (the mass is set by 'set ... density/disc' in the input)
        np.savetxt(f, np.column_stack([np.arange(1, N + 1), types, 2 * rad, np.full(N, rho), pos,
                                       np.zeros(N)]), fmt=["%d", "%d", "%.17g", "%.17g", "%.17g", "%.17g", "%g"])
        f.write("\nVelocities\n\n")
        np.savetxt(f, np.column_stack([np.arange(1, N + 1), vel, np.zeros((N, 3)), omega]),
                   fmt=["%d"] + ["%.17g"] * 6)
    return {"atoms": N, "flowing": n * tile, "bottom": nb * tile, "top": nt * tile, "ylo": ylo, "yhi": yhi}


def _scene_toml(table: dict) -> str:
    """A scene table (scalars in one level of sub-tables) as TOML."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        return repr(v)

    lines = [f"{k} = {val(v)}" for k, v in table.items() if not isinstance(v, dict)]
    for k, v in table.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {val(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def deck_scene_toml(sc, tile: int = 1) -> str:
    """The scene of a deck (``scene.toml``): ``sc`` with ``geometry.L`` (and ``geometry.n``) times ``tile``."""
    table = sc.to_dict()
    if not sc.has_top_wall:  # a scene file may not name the pressure control of a top wall it lacks
        table["drive"].pop("pressure_control", None)
    table["geometry"]["L"] = sc.geometry.L * tile
    if table["geometry"].get("n"):
        table["geometry"]["n"] = sc.geometry.n * tile
    return _scene_toml(table)


def _le_lines(scene, sim, tile: int) -> list[str]:
    """The Lees-Edwards part of ``in.granrheo``: the sheared triclinic box and its height control.

    LAMMPS 20220106 has no barostat for a triclinic box that is also first order (``fix press/berendsen``
    refuses triclinic boxes; ``fix nph`` is Nose-Hoover's second-order box and drags the grains), so the height
    follows our law ``dLy/dt = (F_y - P L) / g`` (``step._le_stress_and_height``) integrated explicitly:
    ``Ly(t) = Ly0 + (L / g) dt sum_k (P_yy,k - P)``, the sum from the running mean of LAMMPS's ``P_yy``
    (``fix ave/time ... ave running`` every step) times the steps, fed to ``fix deform y variable`` (relative
    to the box at the start of each run: ``lyrun``). Its rate variable is 0: LAMMPS adds that rate to the y
    velocity of every image across y (ghost atoms, ``remap v``), and the instantaneous ``(L / g) (P_yy - P)``
    of a 1000-grain cell (about 0.1 sqrt(P/m)) acting on the boundary's contacts made the mean velocity
    jump there (the measured shear rate 3 % below ``V / Ly``, 2.4 sigma, at I = 0.1; with rate 0 it is
    ``V / Ly`` within 0.3 %, docs/lammps.md); our images carry no such velocity."""
    from ..dem import step as K

    V = float(sim.sys.sc[K.S_V])
    shear = f"fix             shear all deform 1 xy vel {V:.17g}"
    if not scene.drive.pressure_control:
        return [shear + " remap v flip yes   # V = gamma_dot Ly"]
    # our gain, times the tile: K copies along x have K times the contacts and the stiffness of the height,
    # and the same relaxation rate of Ly (the prepared cell's gain on a K times longer cell would relax K
    # times faster than the step that checked it can, System.le_pressure_gain)
    g = float(sim.sys.prm[K.P_GP]) * tile
    P = scene.drive.P
    return [
        "compute         ps all pressure thermo_temp",
        "variable        pyy equal c_ps[2]",
        "fix             pavg all ave/time 1 1 1 v_pyy ave running   # mean P_yy since this line",
        "variable        s0 equal $(step)",
        "variable        ly0 equal $(ly)",
        "variable        lyrun equal $(ly)",
        f"variable        gain equal {scene.geometry.L * tile:.17g}/{g:.17g}   # L / g, g = our gain",
        f"variable        lyt equal v_ly0+v_gain*dt*(step-v_s0+1)*(f_pavg-{P:.17g})",
        "variable        dly equal v_lyt-v_lyrun",
        "variable        rly equal 0.0   # no v_y shift of the images (ours has none; see the docstring)",
        shear + " y variable v_dly v_rly remap v flip yes   # V = gamma_dot Ly; Ly by our pressure law",
    ]


def input_script(scene, sim, counts: dict, tile: int = 1) -> str:
    """The LAMMPS input of the deck (``in.granrheo``)."""
    m, g, d = scene.material, scene.geometry, scene.drive
    kn = scene.kn
    L = g.L * tile
    rate = _rate(sim)
    dt = scene.dt
    nevery = max(1, int(round(1.0 / (scene.run.samples_per_strain * rate * dt))))
    ttrans = scene.run.transient_strain / rate
    tavg = scene.run.strain / rate
    rho = units.grain_density(scene.grains.polydispersity)
    has_top = counts["top"] > 0
    lines = [f"# granrheo {_version()} LAMMPS deck of scene '{scene.name}' ({counts['flowing']} flowing grains, "
             f"L = {L:g} d)",
             "# Run:      lmp -in in.granrheo            (MPI: mpirun -np N lmp -in in.granrheo)",
             "# Measure:  granrheo measure grains.dump pairs.dump --walls walls.txt --scene scene.toml --out DIR",
             "# Variables (-var NAME VALUE): ttrans (time sheared before the averaging), tavg (averaged time),",
             "#   nevery (steps between dumped frames). Reduced units: d = 1, m = 1, P = 1 (units lj).",
             "#",
             "# Differences from granrheo's engine running this scene:"]
    lines += [f"#  - {t}" for t in differences(scene, tile)]
    tangential = (f"tangential linear_history {m.kt_over_kn * kn:.17g} 0.0 {m.mu:.17g}" if m.mu > 0
                  else "tangential linear_nohistory 0.0 0.0")
    limit = " limit_damping" if m.clip_attractive else ""
    lines += [
        "",
        f"variable        ttrans index {ttrans:.6g}",
        f"variable        tavg   index {tavg:.6g}",
        f"variable        nevery index {nevery}",
        "",
        "dimension       2",
        "units           lj",
        "atom_style      sphere",
        "atom_modify     map array",
        "boundary        p p p" if scene.lees_edwards else "boundary        p m p",
        "comm_modify     vel yes",
        "newton          off",
        f"read_data       {DATA}",
        f"set             type 1*3 density/disc {rho:.17g}   # mass = rho pi d^2 / 4, mean grain mass 1",
        "group           flow type 1",
        "group           bot  type 2",
        "group           top  type 3",
        f"neighbor        {scene.run.skin:.6g} bin",
        "neigh_modify    delay 0 every 1 check yes exclude type 2 2 exclude type 3 3 exclude type 2 3",
        "pair_style      granular",
        f"pair_coeff      * * hooke {kn:.17g} {tsuji_input(m.e):.17g} {tangential} damping tsuji{limit}",
        f"timestep        {dt:.17g}   # {scene.run.dt_over_tau_c:g} tau_c",
        "",
        "fix             integ flow nve/sphere disc",
    ]
    if scene.lees_edwards:
        lines += _le_lines(scene, sim, tile)
    else:
        lines += ["fix             fr bot freeze"]
    if has_top:
        if scene.pressure_controlled:
            lines += ["fix             wall top rigid single force * off on off torque * off off off",
                      f"variable        fext equal -{d.P:.17g}*lx/count(top)",
                      "fix             load top addforce 0.0 v_fext 0.0"]
        else:
            lines += [f"fix             wall top move linear {sim.state.V:.17g} 0.0 0.0"]
    if g.gravity > 0:
        th = math.radians(g.angle_deg)
        gx, gy = math.sin(th), -math.cos(th)
        lines += [f"fix             grav flow gravity {g.gravity:.17g} vector {gx:.17g} {gy:.17g} 0.0"]
    lines += ["fix             e2d all enforce2d", ""]
    top = "xcm(top,y)" if has_top else "0.0"
    if scene.lees_edwards:  # walls.txt: the cell height and L sigma_yy, L sigma_xy of LAMMPS's pressure tensor
        lines += [
            "variable        ytop equal ly",
            "variable        tt equal time",
            None if scene.drive.pressure_control else "compute         ps all pressure thermo_temp",
            "variable        fxt equal c_ps[4]*lx   # -fxt / fyt = -sigma_xy / sigma_yy",
            "variable        fyt equal c_ps[2]*lx",
            "variable        fxb equal 0.0",
            "variable        fyb equal 0.0",
            "thermo_style    custom step time ly xy pyy pxy ke",
        ]
    else:
        lines += [
            f"variable        ytop equal {top}",
            "variable        tt equal time",
            "compute         fw top reduce sum fx fy" if has_top else "",
            f"variable        fxt equal {'c_fw[1]' if has_top else '0.0'}",
            (f"variable        fyt equal c_fw[2]+{d.P:.17g}*lx   # the grains' force on the top wall"
             if has_top and scene.pressure_controlled else
             f"variable        fyt equal {'c_fw[2]' if has_top else '0.0'}"),
            "variable        fxb equal f_fr[1]",
            "variable        fyb equal f_fr[2]",
            "thermo_style    custom step time v_ytop v_fxt v_fyt ke"]
    lines += [
        "thermo_modify   norm no lost error",
        "thermo          10000",
        "",
        "# ---- transient (not measured)",
        f"run             $(round(v_ttrans/{dt:.17g}))",
        "",
        "variable        lyrun equal $(ly)" if scene.lees_edwards and scene.drive.pressure_control else None,
        "# ---- averaging: frames every nevery steps, wall forces averaged over each interval",
        f"fix             walls all ave/time 1 ${{nevery}} ${{nevery}} v_tt v_ytop v_fxt v_fyt v_fxb v_fyb file {WALLS}",
        f"dump            grains all custom ${{nevery}} {GRAINS_DUMP} id type radius x y vx vy omegaz",
        "dump_modify     grains sort id",
    ]
    # the pair forces, for the contact stress and the fabric (PAIR_COLUMNS)
    lines += ["compute         pl all pair/local fx fy p1 p2",
              "compute         pp all property/local patom1 patom2",
              f"dump            pairs all local ${{nevery}} {PAIRS_DUMP} c_pp[1] c_pp[2] c_pl[1] c_pl[2] c_pl[3] c_pl[4]",
              f"run             $(round(v_tavg/{dt:.17g}))", ""]
    return "\n".join(x for x in lines if x is not None) + "\n"


def _version() -> str:
    from .. import __version__

    return __version__


def _check_exportable(scene):
    if scene.geometry.walls == "none":
        raise ConfigError("geometry.walls = 'none': nothing to export (no walls, no drive)")
    if scene.run.integrator != "verlet":
        raise ConfigError("run.integrator = 'gear': LAMMPS integrates with velocity Verlet; export a verlet scene")


def export_lammps(scene, out, sets=(), tile: int = 1, quiet: bool = True) -> dict:
    """Write a LAMMPS deck of ``scene`` (a file, a table or a Scene; ``sets`` as ``--set``) to ``out``:
    ``in.granrheo``, ``data.granrheo`` (our prepared packing, repeated ``tile`` times along x) and
    ``scene.toml`` (the scene of the deck, ``geometry.L`` times ``tile``). Returns ``{"dir", "input", "data",
    "scene", "differences", "atoms"}``."""
    from ..dem.scene import Scene, load_scene, scene_from_dict

    if isinstance(scene, (str, Path)):
        sc = load_scene(scene, list(sets))
    elif isinstance(scene, dict):
        sc = scene_from_dict(scene, overrides=list(sets))
    elif isinstance(scene, Scene):
        sc = scene_from_dict(scene.to_dict(), overrides=list(sets)) if sets else scene
    else:
        raise TypeError("scene must be a scene file, a parsed scene table (dict) or a Scene")
    if int(tile) < 1:
        raise ConfigError(f"--tile {tile}: the number of copies along x must be >= 1")
    _check_exportable(sc)
    tsuji_input(sc.material.e)  # refuse an e LAMMPS cannot damp before the preparation
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sim = prepared_simulation(sc)
    counts = write_data(out / DATA, sim, tile=int(tile))
    (out / INPUT).write_text(input_script(sc, sim, counts, tile=int(tile)))
    (out / SCENE).write_text(deck_scene_toml(sc, int(tile)))
    return {"dir": str(out), "input": str(out / INPUT), "data": str(out / DATA), "scene": str(out / SCENE),
            "differences": differences(sc, int(tile)), "atoms": counts["atoms"]}
