"""Frames of another code's run: LAMMPS custom and local dumps, per-frame npz and VTU files.

A :class:`Frame` is one configuration: per grain its ``kind`` (0 flowing, 1 bottom wall, 2 top wall), radius,
position, velocity and rotation rate, and optionally the contact forces as pairs of grain indices with the
force exerted by the first on the second. The readers:

* LAMMPS ``dump custom`` files (one or many frames each) with the columns ``id type radius x y vx vy`` and
  ``omegaz`` (or ``wz``); types 1, 2, 3 are flowing, bottom-wall and top-wall grains (the decks of
  ``granrheo export lammps``); ``dump local`` files with the pair forces of ``compute pair/local`` in the
  column order ``PAIR_COLUMNS`` of ``granrheo.interop.lammps`` (``patom1 patom2 fx fy p1 p2``: the ids and
  the normal and tangential force on ``patom1``), matched to the grain frames by time step;
* npz files, one frame each: ``pos (N, 2)``, ``vel (N, 2)``, ``omega (N,)``, ``rad (N,)``, ``kind (N,)``,
  ``time``; optional ``pairs (K, 2)`` and ``force (K, 2)`` (by ``pairs[:, 0]`` on ``pairs[:, 1]``),
  ``sliding (K,)``, and ``u_ref``, ``w_ref``, ``bins`` (the reference profiles of the velocity
  fluctuations, on the slabs ``bins = (y0, width, count)``);
* VTU files (meshio) as our ``particles.vtu``: point data ``radius``, ``velocity``, ``omega``, ``kind``; the
  time from field data ``time`` if present.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigError


@dataclass
class Frame:
    time: float
    kind: np.ndarray
    rad: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    omega: np.ndarray
    step: int = -1
    pairs: np.ndarray | None = None   # (K, 2) indices into the arrays above
    force: np.ndarray | None = None   # (K, 2) force exerted by pairs[:, 0] on pairs[:, 1]
    sliding: np.ndarray | None = None  # (K,) 0 / 1, if the source recorded it
    extra: dict = field(default_factory=dict)  # u_ref, w_ref, bins


_COLUMNS = {"id": ("id",), "type": ("type",), "radius": ("radius",), "x": ("x",), "y": ("y",),
            "vx": ("vx",), "vy": ("vy",), "omega": ("omegaz", "wz", "omega")}


def _blocks(path: Path):
    """The ``ITEM:`` blocks of a LAMMPS dump: yields (step, box lines, header words, rows array)."""
    with open(path) as f:
        line = f.readline()
        while line:
            if not line.startswith("ITEM: TIMESTEP"):
                raise ConfigError(f"{path}: not a LAMMPS dump (expected 'ITEM: TIMESTEP', got {line.strip()[:40]!r})")
            step = int(f.readline())
            f.readline()  # ITEM: NUMBER OF ATOMS / ENTRIES
            count = int(f.readline())
            box_head = f.readline()
            box = [f.readline().split() for _ in range(3)]
            head = f.readline().split()[2:]
            rows = np.loadtxt(f, max_rows=count, ndmin=2) if count else np.zeros((0, len(head)))
            yield step, box_head, box, head, rows
            line = f.readline()


def dump_kind(path: Path) -> str:
    """``atoms``, ``local`` (LAMMPS dumps), ``npz``, ``vtu`` or ``walls`` (a ``fix ave/time`` file)."""
    path = Path(path)
    if path.suffix == ".npz":
        return "npz"
    if path.suffix == ".vtu":
        return "vtu"
    try:
        with open(path) as f:
            head = [f.readline() for _ in range(4)]
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text dump, npz or vtu file") from None
    if head[0].startswith("# Time-averaged"):
        return "walls"
    if head[0].startswith("ITEM: TIMESTEP"):
        return "local" if "ENTRIES" in head[2] else "atoms"
    raise ConfigError(f"{path}: not a LAMMPS dump, npz or vtu file (first line {head[0].strip()[:40]!r})")


def read_atoms_dump(path: Path, dt: float | None = None) -> list[Frame]:
    """The frames of a LAMMPS ``dump custom`` file (time = step x ``dt`` unless it has a ``time`` column)."""
    out = []
    for step, _bh, box, head, rows in _blocks(path):
        col = {}
        for key, names in _COLUMNS.items():
            hit = [head.index(n) for n in names if n in head]
            if not hit:
                raise ConfigError(f"{path}: dump column {names[0]!r} missing (it has {' '.join(head)}); dump "
                                  "id type radius x y vx vy omegaz")
            col[key] = hit[0]
        order = np.argsort(rows[:, col["id"]])
        r = rows[order]
        kind = r[:, col["type"]].astype(int) - 1
        if kind.min() < 0 or kind.max() > 2:
            raise ConfigError(f"{path}: atom types must be 1 (flowing), 2 (bottom wall), 3 (top wall); found "
                              f"{sorted(set((kind + 1).tolist()))}")
        t = float(r[0, head.index("time")]) if "time" in head else (step * dt if dt else float(step))
        out.append(Frame(time=t, step=step, kind=kind, rad=r[:, col["radius"]].copy(),
                         pos=np.column_stack([r[:, col["x"]], r[:, col["y"]]]),
                         vel=np.column_stack([r[:, col["vx"]], r[:, col["vy"]]]),
                         omega=r[:, col["omega"]].copy(), extra={"ids": r[:, col["id"]].astype(np.int64),
                                                                 "xlo": float(box[0][0])}))
    return out


def read_local_dump(path: Path) -> dict:
    """{step: (ids (K, 2), force on the first id (K, 2))} of a ``dump local`` of pair forces (PAIR_COLUMNS)."""
    out = {}
    for step, _bh, _box, head, rows in _blocks(path):
        if rows.shape[1] < 6:
            raise ConfigError(f"{path}: a pair dump needs the columns patom1 patom2 fx fy p1 p2 (normal and "
                              f"tangential force on patom1); it has {len(head)}")
        ids = rows[:, :2].astype(np.int64)
        f = rows[:, 2:4] + rows[:, 4:6]
        out[step] = (ids, f)
    return out


def attach_pairs(frames: list[Frame], pairs: dict) -> None:
    """Give each frame the pair forces of its step (ids -> indices; the force turned into the one exerted by
    the first grain on the second; pairs listed twice, as MPI ranks may, are counted once)."""
    for fr in frames:
        if fr.step not in pairs:
            continue
        ids, f_on_first = pairs[fr.step]
        where = np.searchsorted(fr.extra["ids"], ids)
        where = np.clip(where, 0, len(fr.extra["ids"]) - 1)
        if not np.array_equal(fr.extra["ids"][where], ids):
            raise ConfigError(f"pair dump at step {fr.step}: atom ids not in the grain dump of that step")
        lo, hi = np.minimum(where[:, 0], where[:, 1]), np.maximum(where[:, 0], where[:, 1])
        _, first = np.unique(lo * (len(fr.kind) + 1) + hi, return_index=True)
        fr.pairs = where[first]
        fr.force = -f_on_first[first]


def read_npz_frame(path: Path) -> Frame:
    with np.load(path) as z:
        missing = [k for k in ("pos", "vel", "omega", "rad", "kind", "time") if k not in z.files]
        if missing:
            raise ConfigError(f"{path}: frame arrays {', '.join(missing)} missing (a frame has pos, vel, omega, "
                              "rad, kind, time; optionally pairs, force, sliding, u_ref, w_ref, bins)")
        fr = Frame(time=float(z["time"]), kind=z["kind"].astype(int), rad=z["rad"].astype(float),
                   pos=z["pos"].astype(float), vel=z["vel"].astype(float), omega=z["omega"].astype(float),
                   step=int(z["step"]) if "step" in z.files else -1)
        if "pairs" in z.files:
            if "force" not in z.files:
                raise ConfigError(f"{path}: pairs without force (the force exerted by pairs[:, 0] on pairs[:, 1])")
            fr.pairs, fr.force = z["pairs"].astype(np.int64), z["force"].astype(float)
            if "sliding" in z.files:
                fr.sliding = z["sliding"].astype(np.int64)
        for k in ("u_ref", "w_ref", "bins"):
            if k in z.files:
                fr.extra[k] = np.asarray(z[k], dtype=float)
    return fr


def write_npz_frame(path: Path, frame: Frame) -> None:
    """``read_npz_frame``'s format (what another code, or a test, writes)."""
    from ..io import save_npz

    arrays = dict(time=np.array(frame.time), step=np.array(frame.step), kind=frame.kind, rad=frame.rad,
                  pos=frame.pos, vel=frame.vel, omega=frame.omega)
    if frame.pairs is not None:
        arrays.update(pairs=frame.pairs, force=frame.force)
        if frame.sliding is not None:
            arrays["sliding"] = frame.sliding
    arrays.update({k: np.asarray(v) for k, v in frame.extra.items() if k in ("u_ref", "w_ref", "bins")})
    save_npz(path, **arrays)


def read_vtu_frame(path: Path, index: int) -> Frame:
    import meshio

    m = meshio.read(path)
    pd = m.point_data
    missing = [k for k in ("radius", "velocity", "omega", "kind") if k not in pd]
    if missing:
        raise ConfigError(f"{path}: point data {', '.join(missing)} missing (radius, velocity, omega, kind)")
    t = float(np.ravel(m.field_data["time"])[0]) if "time" in m.field_data else float(index)
    return Frame(time=t, kind=np.asarray(pd["kind"]).astype(int).ravel(), rad=np.asarray(pd["radius"], float).ravel(),
                 pos=np.asarray(m.points[:, :2], float), vel=np.asarray(pd["velocity"], float)[:, :2],
                 omega=np.asarray(pd["omega"], float).ravel(), extra={"time_from_index": "time" not in m.field_data})


def read_walls(path: Path) -> np.ndarray:
    """Rows ``(step, time, y_top, Fx_top, Fy_top, Fx_bot, Fy_bot)`` of the deck's ``walls.txt``."""
    rows = np.loadtxt(path, comments="#", ndmin=2)
    if rows.shape[1] != 7:
        raise ConfigError(f"{path}: expected 7 columns (step time ytop fxt fyt fxb fyb), got {rows.shape[1]}")
    return rows


def read_frames(paths, dt: float | None = None) -> tuple[list[Frame], np.ndarray | None]:
    """All frames of ``paths`` (any mix of the formats), in time order, with the pair forces attached, and the
    wall forces of a ``walls.txt`` among them (or None)."""
    frames, pairs, walls = [], {}, None
    vtu = 0
    for p in map(Path, paths):
        if not p.exists():
            raise ConfigError(f"{p}: no such file")
        kind = dump_kind(p)
        if kind == "atoms":
            frames += read_atoms_dump(p, dt)
        elif kind == "local":
            pairs.update(read_local_dump(p))
        elif kind == "npz":
            frames.append(read_npz_frame(p))
        elif kind == "vtu":
            frames.append(read_vtu_frame(p, vtu))
            vtu += 1
        else:
            walls = read_walls(p)
    if not frames:
        raise ConfigError("no grain frames among the files (LAMMPS dump custom, .npz or .vtu)")
    if pairs:
        attach_pairs(frames, pairs)
    frames.sort(key=lambda f: f.time)
    return frames, walls


def frame_of_system(s, **extra) -> Frame:
    """The current state of our ``System`` ``s`` (walled cell) as a Frame with the observer's contact forces
    and sliding flags (``observers.contact_forces``); ``extra``: ``u_ref``, ``w_ref``, ``bins``."""
    from ..dem.observers import contact_forces

    kind = np.zeros(s.N, dtype=np.int64)
    kind[s.n: s.n + s.nb] = 1
    kind[s.n + s.nb:] = 2
    pi, pj, force, slide = contact_forces(s)
    return Frame(time=s.time, step=s.steps, kind=kind, rad=s.rad.copy(), pos=s.pos.copy(), vel=s.vel.copy(),
                 omega=s.omega.copy(), pairs=np.column_stack([pi, pj]), force=force, sliding=slide,
                 extra={k: np.array(v, dtype=float) for k, v in extra.items()})


def write_lammps_dumps(frames: list[Frame], atoms: Path, pairs: Path | None = None) -> None:
    """``frames`` as a LAMMPS ``dump custom`` (id type radius x y vx vy omegaz) and, if they carry forces, a
    ``dump local`` of PAIR_COLUMNS (the whole force on ``patom1`` in the normal columns, zeros in the
    tangential ones), in full precision: what ``read_frames`` reads back."""
    with open(atoms, "w") as fa, (open(pairs, "w") if pairs is not None else _Null()) as fp:
        for fr in frames:
            N = len(fr.kind)
            lo, hi = float(fr.pos[:, 1].min()) - 2.0, float(fr.pos[:, 1].max()) + 2.0
            xhi = float(fr.extra.get("L", np.max(fr.pos[:, 0]) + 1.0))
            fa.write(f"ITEM: TIMESTEP\n{fr.step}\nITEM: NUMBER OF ATOMS\n{N}\nITEM: BOX BOUNDS pp mm pp\n"
                     f"0 {xhi!r}\n{lo!r} {hi!r}\n-0.5 0.5\nITEM: ATOMS id type radius x y vx vy omegaz\n")
            np.savetxt(fa, np.column_stack([np.arange(1, N + 1), fr.kind + 1, fr.rad, fr.pos, fr.vel, fr.omega]),
                       fmt=["%d", "%d"] + ["%.17g"] * 6)
            if pairs is not None and fr.pairs is not None:
                K = len(fr.pairs)
                fp.write(f"ITEM: TIMESTEP\n{fr.step}\nITEM: NUMBER OF ENTRIES\n{K}\nITEM: BOX BOUNDS pp mm pp\n"
                         f"0 {xhi!r}\n{lo!r} {hi!r}\n-0.5 0.5\nITEM: ENTRIES c_pp[1] c_pp[2] c_pl[1] c_pl[2] c_pl[3] "
                         "c_pl[4]\n")
                on_first = -fr.force
                np.savetxt(fp, np.column_stack([fr.pairs + 1, on_first, np.zeros((K, 2))]),
                           fmt=["%d", "%d"] + ["%.17g"] * 4)


class _Null:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False

    def write(self, s):
        pass
