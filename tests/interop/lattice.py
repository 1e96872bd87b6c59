"""Hand-built frames: a square lattice of touching disks with known bond forces (tests/interop)."""

import numpy as np

from granrheo.interop.frames import Frame

NX, NY = 10, 10
GD = 0.1


def lattice_frame(f, t, s, g, time, slide=0, rad=0.5005, gd=None):
    """NX x NY flowing disks of radius ``rad`` on the unit square lattice between two wall rows; every
    horizontal bond carries the force ``(f, t)``, every vertical one ``(s, g)`` (exerted by the left / lower
    grain); velocities ``u = gd y`` (default ``GD``), given with the reference profile of the fluctuations."""
    gd = GD if gd is None else gd
    xs = np.arange(NX) + 0.5
    rows = np.arange(NY + 2)  # row 0 the bottom wall, row NY + 1 the top wall
    pos = np.array([[x, float(y)] for y in rows for x in xs])
    kind = np.where(pos[:, 1] == 0, 1, np.where(pos[:, 1] == NY + 1, 2, 0))
    idx = np.arange(len(pos)).reshape(NY + 2, NX)
    pairs, force = [], []
    for r in range(NY + 2):
        for c in range(NX):
            if 1 <= r <= NY:  # horizontal bonds of the flowing rows (periodic in x)
                pairs.append((idx[r, c], idx[r, (c + 1) % NX]))
                force.append((f, t))
            if r <= NY:  # vertical bonds, walls included
                pairs.append((idx[r, c], idx[r + 1, c]))
                force.append((s, g))
    N = len(pos)
    vel = np.zeros((N, 2))
    vel[:, 0] = np.where(kind == 1, 0.0, gd * pos[:, 1])
    nb = 2 * (NY + 2)
    yc = np.arange(nb) + 0.5
    return Frame(time=time, kind=kind, rad=np.full(N, rad), pos=pos, vel=vel, omega=np.zeros(N),
                 step=int(time * 100), pairs=np.array(pairs), force=np.array(force, float),
                 sliding=np.full(len(pairs), slide),
                 extra={"bins": np.array([0.0, 1.0, nb]), "u_ref": gd * yc, "w_ref": np.zeros(nb)})
