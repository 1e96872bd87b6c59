"""Wall roughness, ``geometry.wall_d`` (the seed paper's rough walls of half and twice the flowing size):
the glued rows take the scaled diameter distribution and the loose packing starts clear of them."""

import numpy as np
import pytest

from granrheo.config import ConfigError
from granrheo.dem.scene import load_scene
from granrheo.dem.simulation import build_system


def _system(*sets):
    return build_system(load_scene("dem/plane_shear.toml", ["geometry.n=200", "geometry.L=20", "measure.exclude=1", *sets]))


def _min_gap(s):
    """Smallest surface gap between a flowing grain and a wall grain (periodic in x)."""
    n = s.n
    pos, rad = s.pos[: s.N], s.rad[: s.N]
    dx = pos[:n, None, 0] - pos[None, n:, 0]
    dx -= 20.0 * np.round(dx / 20.0)
    dy = pos[:n, None, 1] - pos[None, n:, 1]
    return float((np.hypot(dx, dy) - rad[:n, None] - rad[None, n:]).min())


@pytest.mark.parametrize("wall_d", [0.5, 2.0])
def test_wall_rows_take_the_scaled_diameters(repo_root, wall_d, monkeypatch):
    monkeypatch.chdir(repo_root)
    s = _system(f"geometry.wall_d={wall_d}")
    walls = 2 * s.rad[s.n: s.N]
    # a row closes over L = 20: its mean diameter is L / count, the stretch of the last grain is < 1 grain
    assert abs(walls[: s.nb].sum() - 20.0) < 1e-9
    assert walls.mean() == pytest.approx(wall_d, rel=0.1)
    assert walls.min() >= 0.8 * wall_d * 0.9 and walls.max() <= 1.2 * wall_d * 1.1
    assert s.nb == pytest.approx(20.0 / wall_d, rel=0.15)
    assert _min_gap(s) > 0.0


def test_default_walls_are_the_flowing_distribution(repo_root, monkeypatch):
    monkeypatch.chdir(repo_root)
    a, b = _system(), _system("geometry.wall_d=1")
    assert np.array_equal(a.pos[: a.N], b.pos[: b.N]) and np.array_equal(a.rad[: a.N], b.rad[: b.N])
    assert 2 * a.rad[a.n: a.N].mean() == pytest.approx(1.0, rel=0.05)


def test_wall_d_out_of_range_is_refused(repo_root, monkeypatch):
    monkeypatch.chdir(repo_root)
    with pytest.raises(ConfigError, match="geometry.wall_d"):
        _system("geometry.wall_d=0")
