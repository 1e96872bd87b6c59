"""Scene files: validation errors name the key; overrides; the resolved scene round-trips."""

import pytest

from granrheo.config import ConfigError
from granrheo.dem.scene import load_scene, scene_from_dict


@pytest.mark.parametrize("sets,match", [
    (["material.e=1.5"], r"material\.e = 1\.5 is out of range"),
    (["material.mu=-1"], r"material\.mu"),
    (["material.colour=3"], r"unknown key material\.colour"),
    (["run.integrator=rk4"], r"run\.integrator = 'rk4' is not allowed"),
    (["drive.I=0", "drive.V=0"], r"drive\.I or drive\.V"),
    (["geometry.walls=base"], r"geometry\.gravity|drive\.I"),
    (["run.dt_over_tau_c=1"], r"run\.dt_over_tau_c"),
    (["bogus"], r"expected KEY=VALUE"),
])
def test_bad_values_are_one_line_errors(repo_root, sets, match):
    with pytest.raises(ConfigError, match=match) as exc:
        load_scene(repo_root / "dem/plane_shear.toml", sets)
    assert "\n" not in str(exc.value)


def test_overrides_and_round_trip(repo_root):
    s = load_scene(repo_root / "dem/plane_shear.toml", ["drive.I=0.05", "material.mu=0"])
    assert s.drive.I == 0.05 and s.material.mu == 0.0
    assert scene_from_dict(s.to_dict()) == s


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_scene(tmp_path / "nope.toml")
    p = tmp_path / "bad.toml"
    p.write_text("[grains\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scene(p)


def test_docs_list_every_key_with_its_default(repo_root):
    """docs/dem.md's key table is the one generated from the dataclasses (so a default, e.g. that of
    drive.I_control, is stated in one place); regenerate it with
    ``python -m granrheo.dem.scene docs/dem.md``."""
    from granrheo.config import describe
    from granrheo.dem.scene import Drive, Scene, keys_markdown, with_keys_table

    text = (repo_root / "docs/dem.md").read_text()
    assert with_keys_table(text) == text, "docs/dem.md: the scene-key table is stale; regenerate it"
    table = keys_markdown()
    assert len(table.splitlines()) == 2 + len(describe(Scene))
    assert f'| `drive.I_control` | str | `"{Drive().I_control}"` |' in table
