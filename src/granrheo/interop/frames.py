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
  fluctuations, on the slabs ``bins = (y0, width, count)``), and for the Lees-Edwards cell ``ly``,
  ``off``, ``vle`` (height, image offset, image velocity);
* VTU files (meshio) as our ``particles.vtu``: point data ``radius``, ``velocity``, ``omega``, ``kind``; the
  time from field data ``time`` if present.

A LAMMPS dump with a triclinic box (``ITEM: BOX BOUNDS xy xz yz``, the Lees-Edwards decks) gives each frame
the cell height and the tilt ``xy`` as the image offset (``atoms_frame``). ``FrameSource`` reads the frames
one at a time (the dumps indexed first, each block parsed when it is reached); ``read_frames`` holds them
all.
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


@dataclass
class Block:
    """One ``ITEM: TIMESTEP`` block of a LAMMPS dump, indexed (``index_dump``) but not parsed: its rows are the
    bytes ``[start, end)`` of ``path``."""
    path: Path
    step: int
    box_head: str
    box: list
    head: list
    start: int
    end: int
    count: int

    def rows(self) -> np.ndarray:
        """The block's rows, ``(count, len(head))``."""
        if not self.count:
            return np.zeros((0, len(self.head)))
        with open(self.path, "rb") as f:
            f.seek(self.start)
            buf = f.read(self.end - self.start)
        vals = np.fromstring(buf, sep=" ")  # noqa: NPY201 (text mode: the fast C parser)
        if vals.size != self.count * len(self.head):
            raise ConfigError(f"{self.path}: the block of step {self.step} has {vals.size} values for {self.count} "
                              f"rows of {len(self.head)} columns")
        return vals.reshape(self.count, len(self.head))


def _skip_lines(f, count: int, path) -> None:
    """Move the binary file ``f`` past ``count`` lines (newlines counted in chunks sized from the first line,
    not line by line)."""
    left = count
    if left <= 0:
        return
    pos = f.tell()
    width = len(f.readline()) + 1
    f.seek(pos)
    while left > 0:
        pos = f.tell()
        chunk = f.read(max(4096, int(1.1 * left * width)))
        if not chunk:
            raise ConfigError(f"{path}: the dump ends inside a block ({left} of its rows missing)")
        nl = np.flatnonzero(np.frombuffer(chunk, np.uint8) == 10)
        if len(nl) < left:  # the whole chunk is inside the block
            left -= len(nl)
            continue
        f.seek(pos + int(nl[left - 1]) + 1)
        left = 0


def index_dump(path: Path) -> list[Block]:
    """The blocks of a LAMMPS dump in file order, their rows located but not parsed (memory O(blocks))."""
    out = []
    with open(path, "rb") as f:
        line = f.readline()
        while line:
            if not line.startswith(b"ITEM: TIMESTEP"):
                raise ConfigError(f"{path}: not a LAMMPS dump (expected 'ITEM: TIMESTEP', got "
                                  f"{line.decode(errors='replace').strip()[:40]!r})")
            step = int(f.readline())
            f.readline()  # ITEM: NUMBER OF ATOMS / ENTRIES
            count = int(f.readline())
            box_head = f.readline().decode()
            box = [f.readline().decode().split() for _ in range(3)]
            head = f.readline().decode().split()[2:]
            start = f.tell()
            _skip_lines(f, count, path)
            out.append(Block(path, step, box_head, box, head, start, f.tell(), count))
            line = f.readline()
    return out


def box_geometry(box_head: str, box: list) -> dict:
    """``xlo, lx, ylo, ly, xy`` of a dump's box (``ITEM: BOX BOUNDS``; a triclinic box lists the bounding box and
    the tilts, LAMMPS's ``xlo_bound = xlo + min(0, xy, xz, xy + xz)``, ``xhi_bound = xhi + max(...)``)."""
    b = [[float(v) for v in row] for row in box]
    if "xy" in box_head.split():
        xy, xz, yz = b[0][2], b[1][2], b[2][2]
        xlo = b[0][0] - min(0.0, xy, xz, xy + xz)
        xhi = b[0][1] - max(0.0, xy, xz, xy + xz)
        ylo, yhi = b[1][0] - min(0.0, yz), b[1][1] - max(0.0, yz)
        return {"xlo": xlo, "lx": xhi - xlo, "ylo": ylo, "ly": yhi - ylo, "xy": xy}
    return {"xlo": b[0][0], "lx": b[0][1] - b[0][0], "ylo": b[1][0], "ly": b[1][1] - b[1][0], "xy": None}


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


def atoms_frame(block: Block, dt: float | None = None, vle: float | None = None) -> Frame:
    """The Frame of one block of a LAMMPS ``dump custom`` (time = step x ``dt`` unless it has a ``time`` column).
    A triclinic box (``fix deform xy``: the Lees-Edwards cell of our decks) puts the cell height ``ly``, the
    image offset ``xy`` (``off``) and the image velocity ``vle`` (if given) in ``extra``, and the grains into
    the cell ``[0, ly)``: a grain ``ky`` periods outside (LAMMPS wraps atoms only when it rebuilds its
    neighbour lists) is the image of one inside at ``x - ky xy``, moving at ``v_x - ky vle``."""
    path, head = block.path, block.head
    col = {}
    for key, names in _COLUMNS.items():
        hit = [head.index(n) for n in names if n in head]
        if not hit:
            raise ConfigError(f"{path}: dump column {names[0]!r} missing (it has {' '.join(head)}); dump "
                              "id type radius x y vx vy omegaz")
        col[key] = hit[0]
    rows = block.rows()
    r = rows[np.argsort(rows[:, col["id"]], kind="stable")]
    kind = r[:, col["type"]].astype(int) - 1
    if len(kind) and (kind.min() < 0 or kind.max() > 2):
        raise ConfigError(f"{path}: atom types must be 1 (flowing), 2 (bottom wall), 3 (top wall); found "
                          f"{sorted(set((kind + 1).tolist()))}")
    step = block.step
    t = float(r[0, head.index("time")]) if "time" in head else (step * dt if dt else float(step))
    box = box_geometry(block.box_head, block.box)
    pos = np.column_stack([r[:, col["x"]], r[:, col["y"]]])
    extra = {"ids": r[:, col["id"]].astype(np.int64), "xlo": box["xlo"]}
    vel = np.column_stack([r[:, col["vx"]], r[:, col["vy"]]])
    if box["xy"] is not None:
        y = pos[:, 1] - box["ylo"]
        ky = np.floor(y / box["ly"])
        pos[:, 1] = y - ky * box["ly"]
        pos[:, 0] -= ky * box["xy"]
        extra.update(ly=box["ly"], off=box["xy"], lx=box["lx"])
        if vle is not None:
            vel[:, 0] -= ky * vle
            extra["vle"] = float(vle)
    return Frame(time=t, step=step, kind=kind, rad=r[:, col["radius"]].copy(), pos=pos, vel=vel,
                 omega=r[:, col["omega"]].copy(), extra=extra)


def read_atoms_dump(path: Path, dt: float | None = None) -> list[Frame]:
    """All frames of a LAMMPS ``dump custom`` file (``atoms_frame`` of each block)."""
    return [atoms_frame(b, dt) for b in index_dump(path)]


def local_pairs(block: Block) -> tuple[np.ndarray, np.ndarray]:
    """``(ids (K, 2), force on the first id (K, 2))`` of one block of a ``dump local`` of pair forces
    (PAIR_COLUMNS)."""
    if len(block.head) < 6:
        raise ConfigError(f"{block.path}: a pair dump needs the columns patom1 patom2 fx fy p1 p2 (normal and "
                          f"tangential force on patom1); it has {len(block.head)}")
    rows = block.rows()
    return rows[:, :2].astype(np.int64), rows[:, 2:4] + rows[:, 4:6]


def read_local_dump(path: Path) -> dict:
    """{step: (ids (K, 2), force on the first id (K, 2))} of a ``dump local`` of pair forces (PAIR_COLUMNS)."""
    return {b.step: local_pairs(b) for b in index_dump(path)}


def attach_pair_block(fr: Frame, ids: np.ndarray, f_on_first: np.ndarray) -> None:
    """Give the frame ``fr`` the pair forces of its step (ids -> indices; the force turned into the one exerted by
    the first grain on the second; a pair listed twice, as MPI ranks may, counted once)."""
    where = np.searchsorted(fr.extra["ids"], ids)
    where = np.clip(where, 0, len(fr.extra["ids"]) - 1)
    if not np.array_equal(fr.extra["ids"][where], ids):
        raise ConfigError(f"pair dump at step {fr.step}: atom ids not in the grain dump of that step")
    lo, hi = np.minimum(where[:, 0], where[:, 1]), np.maximum(where[:, 0], where[:, 1])
    _, first = np.unique(lo * (len(fr.kind) + 1) + hi, return_index=True)
    fr.pairs = where[first]
    fr.force = -f_on_first[first]


def attach_pairs(frames: list[Frame], pairs: dict) -> None:
    """``attach_pair_block`` for each frame whose step ``pairs`` (``read_local_dump``) holds."""
    for fr in frames:
        if fr.step in pairs:
            attach_pair_block(fr, *pairs[fr.step])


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
        for k in NPZ_EXTRA:
            if k in z.files:
                fr.extra[k] = np.asarray(z[k], dtype=float) if k in ("u_ref", "w_ref", "bins") else float(z[k])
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
    arrays.update({k: np.asarray(v) for k, v in frame.extra.items() if k in NPZ_EXTRA})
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


#: the per-frame values an npz frame may carry besides its arrays: the slabs and reference profiles of the
#: fluctuations, and the Lees-Edwards cell (height ``ly``, image offset ``off``, image velocity ``vle``)
NPZ_EXTRA = ("u_ref", "w_ref", "bins", "ly", "off", "vle")


class FrameSource:
    """The frames of ``paths`` (any mix of the formats), in time order, read one at a time: iterating parses
    each frame when it is reached (LAMMPS blocks from their indexed bytes, ``index_dump``) and attaches the
    pair forces of its step, so that memory holds one frame; it can be iterated again (the measure takes
    two passes when the frames carry no reference profiles). ``skip``: the time at the start left out.
    ``walls``: the rows of a ``walls.txt`` among the paths (or None)."""

    def __init__(self, paths, dt: float | None = None, skip: float = 0.0):
        self.dt = dt
        self.walls = None
        self._pairs = {}
        entries = []
        vtu = 0
        for p in map(Path, paths):
            if not p.exists():
                raise ConfigError(f"{p}: no such file")
            kind = dump_kind(p)
            if kind == "atoms":
                for b in index_dump(p):
                    t = atoms_frame(b, dt).time if "time" in b.head else (b.step * dt if dt else float(b.step))
                    entries.append((t, "atoms", b))
            elif kind == "local":
                self._pairs.update({b.step: b for b in index_dump(p)})
            elif kind == "npz":
                with np.load(p) as z:
                    t = float(z["time"]) if "time" in z.files else 0.0
                entries.append((t, "npz", p))
            elif kind == "vtu":
                entries.append((read_vtu_frame(p, vtu).time, "vtu", (p, vtu)))
                vtu += 1
            else:
                self.walls = read_walls(p)
        if not entries:
            raise ConfigError("no grain frames among the files (LAMMPS dump custom, .npz or .vtu)")
        entries.sort(key=lambda e: e[0])
        self.vle = self._tilt_rate([e for e in entries if e[1] == "atoms"])
        if skip > 0:
            entries = [e for e in entries if e[0] >= entries[0][0] + skip]
            if not entries:
                raise ConfigError(f"--skip {skip:g}: no frame is left")
        self._entries = entries

    def __len__(self) -> int:
        return len(self._entries)

    @staticmethod
    def _tilt_rate(entries):
        """The image velocity of triclinic dumps: the mean rate of the tilt ``xy`` of their boxes (unwrapped over
        the flips by ``lx``, assuming it moves less than ``lx / 2`` between frames), or None."""
        tilts = [(t, box_geometry(b.box_head, b.box)) for t, _, b in entries]
        tilts = [(t, g["xy"], g["lx"]) for t, g in tilts if g["xy"] is not None]
        if len(tilts) < 2 or tilts[-1][0] <= tilts[0][0]:
            return None
        t, xy, lx = (np.array(v) for v in zip(*tilts))
        d = np.diff(xy)
        d -= lx[1:] * np.round(d / lx[1:])
        return float(np.sum(d) / (t[-1] - t[0]))

    @property
    def has_pairs(self) -> bool:
        return bool(self._pairs)

    def _load(self, kind, what, pairs: bool = True) -> Frame:
        if kind == "atoms":
            fr = atoms_frame(what, self.dt, self.vle)
            if pairs and fr.step in self._pairs:
                attach_pair_block(fr, *local_pairs(self._pairs[fr.step]))
            return fr
        if kind == "npz":
            return read_npz_frame(what)
        return read_vtu_frame(*what)

    def __iter__(self):
        for _, kind, what in self._entries:
            yield self._load(kind, what)

    def grains(self):
        """The frames without their pair forces (the LAMMPS pair dumps left unparsed)."""
        for _, kind, what in self._entries:
            yield self._load(kind, what, pairs=False)


def read_frames(paths, dt: float | None = None) -> tuple[list[Frame], np.ndarray | None]:
    """All frames of ``paths`` in time order, with the pair forces attached, and the wall forces of a
    ``walls.txt`` among them (or None): ``FrameSource`` held in memory."""
    src = FrameSource(paths, dt)
    return list(src), src.walls


def frame_of_system(s, **extra) -> Frame:
    """The current state of our ``System`` ``s`` as a Frame with the observer's contact forces and sliding flags
    (``observers.contact_forces``; in the Lees-Edwards cell its height, image offset and image velocity go to
    ``extra`` as ``ly``, ``off``, ``vle``); ``extra``: ``u_ref``, ``w_ref``, ``bins``."""
    from ..dem.observers import contact_forces, le_geometry

    kind = np.zeros(s.N, dtype=np.int64)
    kind[s.n: s.n + s.nb] = 1
    kind[s.n + s.nb:] = 2
    ly, off, vle = le_geometry(s)
    if ly > 0:
        extra = dict(extra, ly=ly, off=off, vle=vle)
    pi, pj, force, slide = contact_forces(s)
    return Frame(time=s.time, step=s.steps, kind=kind, rad=s.rad.copy(), pos=s.pos.copy(), vel=s.vel.copy(),
                 omega=s.omega.copy(), pairs=np.column_stack([pi, pj]), force=force, sliding=slide,
                 extra={k: (np.array(v, dtype=float) if np.ndim(v) else float(v)) for k, v in extra.items()})


def write_lammps_dumps(frames: list[Frame], atoms: Path, pairs: Path | None = None) -> None:
    """``frames`` as a LAMMPS ``dump custom`` (id type radius x y vx vy omegaz) and, if they carry forces, a
    ``dump local`` of PAIR_COLUMNS (the whole force on ``patom1`` in the normal columns, zeros in the
    tangential ones), in full precision: what ``read_frames`` reads back."""
    with open(atoms, "w") as fa, (open(pairs, "w") if pairs is not None else _Null()) as fp:
        for fr in frames:
            N = len(fr.kind)
            xhi = float(fr.extra.get("L", np.max(fr.pos[:, 0]) + 1.0))
            if "ly" in fr.extra:  # the Lees-Edwards cell: LAMMPS's triclinic box, the tilt xy our offset
                ly, xy = float(fr.extra["ly"]), float(fr.extra["off"])
                box = (f"ITEM: BOX BOUNDS xy xz yz pp pp pp\n{min(0.0, xy)!r} {xhi + max(0.0, xy)!r} {xy!r}\n"
                       f"0 {ly!r} 0\n-0.5 0.5 0\n")
            else:
                lo, hi = float(fr.pos[:, 1].min()) - 2.0, float(fr.pos[:, 1].max()) + 2.0
                box = f"ITEM: BOX BOUNDS pp mm pp\n0 {xhi!r}\n{lo!r} {hi!r}\n-0.5 0.5\n"
            fa.write(f"ITEM: TIMESTEP\n{fr.step}\nITEM: NUMBER OF ATOMS\n{N}\n{box}"
                     "ITEM: ATOMS id type radius x y vx vy omegaz\n")
            np.savetxt(fa, np.column_stack([np.arange(1, N + 1), fr.kind + 1, fr.rad, fr.pos, fr.vel, fr.omega]),
                       fmt=["%d", "%d"] + ["%.17g"] * 6)
            if pairs is not None and fr.pairs is not None:
                K = len(fr.pairs)
                fp.write(f"ITEM: TIMESTEP\n{fr.step}\nITEM: NUMBER OF ENTRIES\n{K}\n{box}ITEM: ENTRIES c_pp[1] c_pp[2] c_pl[1] c_pl[2] c_pl[3] "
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
