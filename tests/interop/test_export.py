"""Deck pieces that need no LAMMPS: the deck's scene file reads back, and what LAMMPS cannot take (the Gear
integrator, restitutions below the reach of its Tsuji damping) is refused with a reason."""

import pytest

from granrheo.interop.lammps import export_lammps, tsuji_input


@pytest.mark.parametrize("name", ["plane_shear", "inclined_plane", "vertical_chute"])
def test_deck_scene_reads_back(repo_root, tmp_path, name):
    """The deck's scene.toml is the scene (with L and n times the tile), readable by granrheo measure."""
    from granrheo.dem.scene import load_scene
    from granrheo.interop.lammps import deck_scene_toml

    sc = load_scene(repo_root / "dem" / f"{name}.toml")
    (tmp_path / "scene.toml").write_text(deck_scene_toml(sc, tile=3))
    back = load_scene(tmp_path / "scene.toml")
    assert back.geometry.L == 3 * sc.geometry.L and back.geometry.n == 3 * sc.geometry.n
    assert back.material == sc.material and back.drive == sc.drive and back.measure == sc.measure


def test_refusals(repo_root, tmp_path):
    from granrheo.config import ConfigError

    with pytest.raises(ConfigError, match="gear"):
        export_lammps(repo_root / "dem" / "plane_shear.toml", tmp_path, sets=["run.integrator=gear"])
    with pytest.raises(ConfigError, match="material.e"):
        tsuji_input(0.05)
