"""Bad input is a clean one-line error naming the file and the key, never a crash.

Property-based (hypothesis): random and malformed scene tables, junk TOML text and bytes,
random ``--set KEY=VALUE`` strings, random LAW.json objects and text, and the same through
``granrheo run`` (whose simulation is replaced by a stub, so that no run starts). Each input
must give either a valid object (which then round-trips) or a :class:`ConfigError` whose
message is one line and names the file (or ``--set``) and a key. Then deterministic cases of
the consistency checks of ``Scene.validate`` with the remedy their message must give.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import tempfile
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granrheo.config import ConfigError, describe, parse_value
from granrheo.dem.scene import Scene, load_scene, scene_from_dict
from granrheo.laws import Law, law_from_dict, load_law

ROOT = Path(__file__).resolve().parent.parent
BASE_PATH = ROOT / "dem" / "plane_shear.toml"
BASE = tomllib.loads(BASE_PATH.read_text())
SECTIONS = ("grains", "material", "geometry", "drive", "run", "measure")
KEYS = [k for k, *_ in describe(Scene)]
FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def check_error(exc: ConfigError, *names: str):
    """One line, names one of ``names`` (the file, ``--set``), and some key or section."""
    msg = str(exc)
    assert msg and "\n" not in msg and "\r" not in msg, repr(msg)
    assert len(msg) < 600, msg
    assert any(n in msg for n in names), msg
    words = SECTIONS + ("name", "unknown", "the file", "not valid TOML", "not a text file", "--set",
                        "friction", "dilatancy", "material", "I_definition", "JSON", "form")
    assert any(w in msg for w in words), msg


# --------------------------------------------------------------------------- value strategies
junk_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.booleans(),
    st.none(),
    st.text(max_size=12),
    st.sampled_from(["verlet", "gear", "shear", "base", "chute", "none", "loose", "dense", "nominal",
                     "central", "Verlet", "", " "]),
    st.lists(st.one_of(st.integers(-5, 5), st.floats(-2, 2)), max_size=3),
    st.dictionaries(st.text(max_size=4), st.integers(-3, 3), max_size=2),
)
#: values near the defaults, so that a fair share of the random scenes are valid
plausible = st.one_of(st.floats(0.0, 2.0), st.floats(1e-3, 50.0), st.integers(0, 400),
                      st.sampled_from([0.0, 0.01, 0.1, 0.9, 1.0, 1e2, 1e4, 1e6, 10.0, 40.0, 5.0, 2.0]))
keys = st.one_of(st.sampled_from(KEYS), st.sampled_from(["material.kapa", "drive.i", "grain.polydispersity",
                                                         "run.dt", "colour", "geometry.walls.x"]),
                 st.text(alphabet="abcxyz._", min_size=1, max_size=12))


def set_key(table: dict, dotted: str, value):
    parts = dotted.split(".")
    node = table
    for p in parts[:-1]:
        nxt = node.get(p)
        if not isinstance(nxt, dict):
            nxt = {}
            node[p] = nxt
        node = nxt
    node[parts[-1]] = value


@st.composite
def scene_tables(draw):
    table = json.loads(json.dumps(BASE)) if draw(st.booleans()) else {}
    for _ in range(draw(st.integers(0, 6))):
        key = draw(keys)
        if not all(key.split(".")):
            continue
        set_key(table, key, draw(st.one_of(junk_values, plausible)))
    if draw(st.integers(0, 9)) == 0:  # a whole section replaced by a value
        table[draw(st.sampled_from(SECTIONS))] = draw(junk_values)
    return table


def check_scene(scene: Scene):
    assert isinstance(scene, Scene)
    assert math.isfinite(scene.dt) and scene.dt > 0
    assert scene.n_flowing >= 1
    assert scene_from_dict(scene.to_dict(), source="again") == scene


# --------------------------------------------------------------------------- scenes
@FUZZ
@given(scene_tables())
def test_random_scene_tables(table):
    try:
        scene = scene_from_dict(table, source="fuzz.toml")
    except ConfigError as exc:
        check_error(exc, "fuzz.toml")
    else:
        check_scene(scene)


def _mutate(text: str, draw) -> str:
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(text)))
        op = draw(st.sampled_from(["delete", "insert", "replace"]))
        junk = draw(st.text(alphabet='[]="\'#.,{}\n 01e-+xyzä\x00', min_size=1, max_size=4))
        if op == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 8)):]
        elif op == "insert":
            text = text[:i] + junk + text[i:]
        else:
            text = text[:i] + junk + text[i + len(junk):]
    return text


@FUZZ
@given(st.data())
def test_junk_toml_files(data):
    base_text = BASE_PATH.read_text()
    kind = data.draw(st.sampled_from(["mutated", "text", "bytes"]))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "junk.toml"
        if kind == "mutated":
            path.write_text(_mutate(base_text, data.draw), encoding="utf-8")
        elif kind == "text":
            path.write_text(data.draw(st.text(max_size=200)), encoding="utf-8", errors="surrogatepass")
        else:
            path.write_bytes(data.draw(st.binary(max_size=200)))
        try:
            scene = load_scene(path)
        except ConfigError as exc:
            check_error(exc, str(path))
        else:
            check_scene(scene)


set_values = st.one_of(
    st.sampled_from(["0.05", "1e4", "-1", "nan", "inf", "-inf", "true", "false", '"verlet"', "verlet", "gear",
                     "[1, 2]", "{a = 1}", "{}", "1e400", "1" * 5000, "0x10", "1_000", "2024-01-01", '"a/b"',
                     "'x'", "\"unterminated", "", " ", "=", "1 # comment", "1\nx = 2", "\x00", "[[1]]",
                     "[" * 3000]),
    st.text(max_size=15),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**20), 10**20).map(str),
)


@st.composite
def set_strings(draw):
    out = []
    for _ in range(draw(st.integers(1, 4))):
        form = draw(st.integers(0, 9))
        if form == 0:
            out.append(draw(st.text(max_size=20)))  # anything at all
        elif form == 1:
            out.append(f"{draw(keys)}")  # no '='
        else:
            out.append(f"{draw(keys)}={draw(set_values)}")
    return out


@FUZZ
@given(set_strings())
def test_random_set_options(sets):
    try:
        scene = load_scene(BASE_PATH, sets)
    except ConfigError as exc:
        check_error(exc, str(BASE_PATH), "--set")
    else:
        check_scene(scene)


@FUZZ
@given(st.text(max_size=40))
def test_parse_value_never_crashes(text):
    try:
        parse_value(text)
    except ConfigError as exc:
        check_error(exc, "--set")


# --------------------------------------------------------------------------- LAW.json
LAWS = [
    {"friction": {"form": "linear", "mu_min": 0.25, "b": 0.9, "mu_min_err": 0.01, "b_err": 0.05,
                  "I_range": [0.001, 0.3]},
     "dilatancy": {"form": "linear", "nu_max": 0.82, "a": 0.35, "nu_max_err": 0.001, "a_err": None,
                   "I_range": [0.001, None]},
     "material": {"grain_density": 1.2565, "mu": 0.4}, "I_definition": "gamma_dot*sqrt(m/P)",
     "source": "sweep"},
    {"friction": {"form": "saturating", "mu_s": 0.25, "mu_2": 0.6, "I_0": 0.3},
     "material": {"grain_density": 1.2565}},
]
LAW_KEYS = ["form", "mu_min", "b", "mu_s", "mu_2", "I_0", "nu_max", "a", "I_range", "mu_min_err", "b_err",
            "mu_s_err", "I_0_err", "a_err", "grain_density"]


@st.composite
def law_objects(draw):
    d = json.loads(json.dumps(draw(st.sampled_from(LAWS))))
    for _ in range(draw(st.integers(0, 4))):
        where = draw(st.sampled_from(["friction", "dilatancy", "material", "top"]))
        op = draw(st.sampled_from(["set", "set", "delete", "replace"]))
        node = d if where == "top" else d.get(where)
        if op == "replace":
            d[draw(st.sampled_from(["friction", "dilatancy", "material", "I_definition", "source"]))] = \
                draw(junk_values)
            continue
        if not isinstance(node, dict):
            continue
        key = draw(st.one_of(st.sampled_from(LAW_KEYS + ["friction", "dilatancy", "I_definition"]),
                             st.text(max_size=6)))
        if op == "delete":
            node.pop(key, None)
        else:
            node[key] = draw(st.one_of(junk_values, plausible, st.floats(-1, 1),
                                       st.lists(st.one_of(st.none(), st.floats(allow_nan=True)),
                                                min_size=2, max_size=2)))
    return d


def check_law(law: Law):
    import numpy as np

    I = np.logspace(-6, 1, 15)
    mu = law.friction.mu(I)
    assert np.all(np.isfinite(mu)) and np.all(mu >= 0)
    assert np.all(np.diff(mu) >= -1e-12)  # friction grows with I
    if law.dilatancy is not None:
        assert np.all(np.isfinite(law.dilatancy.nu(I)))
    assert law.grain_density > 0
    again = law_from_dict(json.loads(json.dumps(law.to_dict())), source="again")
    assert json.dumps(again.to_dict(), sort_keys=True) == json.dumps(law.to_dict(), sort_keys=True)


@FUZZ
@given(law_objects())
def test_random_law_objects(d):
    try:
        law = law_from_dict(d, source="LAW_fuzz.json")
    except ConfigError as exc:
        check_error(exc, "LAW_fuzz.json")
    else:
        check_law(law)


@FUZZ
@given(st.one_of(law_objects().map(json.dumps),
                 law_objects().map(lambda d: json.dumps(d)[: len(json.dumps(d)) // 2]),
                 st.text(max_size=80), st.sampled_from(["[" * 5000, "NaN", "null", "[]", "{}", "1e999"])))
def test_junk_law_files(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "LAW.json"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            law = load_law(path)
        except ConfigError as exc:
            check_error(exc, str(path))
        else:
            check_law(law)


def test_law_messages_name_the_key():
    bad = [
        ({"friction": {"form": "saturating", "mu_s": 0.5, "mu_2": 0.4, "I_0": 0.3}}, r"friction\.mu_2 = 0\.4 must exceed"),
        ({"friction": {"form": "saturating", "mu_s": 0.2, "mu_2": 0.4, "I_0": -1}}, r"friction\.I_0 = -1 must be > 0"),
        ({"friction": {"form": "saturating", "mu_s": 0.2, "mu_2": 0.4, "I0": 0.3}}, r"friction\.I_0 is missing.*I0"),
        ({"friction": {"form": "linear", "mu_min": float("nan"), "b": 1}}, r"friction\.mu_min must be a finite"),
        ({"friction": {"form": "linear", "mu_min": 0.2, "b": 1, "b_err": -0.1}}, r"friction\.b_err = -0\.1"),
        ({"friction": {"form": "linear", "mu_min": 0.2, "b": 1, "I_range": [0.3, 0.1]}}, r"friction\.I_range"),
        ({"friction": {"form": ["linear"]}}, r"friction\.form = a list|friction\.form = \['linear'\]"),
        ({"friction": {"form": "Linear", "mu_min": 0.2, "b": 1}}, r"did you mean linear"),
        ({"friction": {"form": "linear", "mu_min": 0.2, "b": 1}, "dilatancy": {"form": "linear", "nu_max": 1.2,
                                                                              "a": 0.3}}, r"dilatancy\.nu_max = 1\.2"),
        ({"friction": {"form": "linear", "mu_min": 0.2, "b": 1}, "material": {"grain_density": "x"}},
         r"material\.grain_density"),
        ({"frction": {}}, r"friction is missing \(did you mean frction\?\)"),
    ]
    for d, match in bad:
        with pytest.raises(ConfigError, match=match) as exc:
            law_from_dict(d, source="L.json")
        check_error(exc.value, "L.json")
    # a standard error the fit could not estimate is written as null (NaN): accepted
    law = law_from_dict({"friction": {"form": "linear", "mu_min": 0.2, "b": 1, "b_err": None},
                         "material": {"grain_density": 1.2565}})
    assert math.isnan(law.friction.b_err)


# --------------------------------------------------------------------------- the command line
class _StubSimulation:
    """Stands in for the DEM: a scene that loads is 'stopped' at once, so no run starts."""

    def __init__(self, scene, out, quiet=True, progress=None):
        self.scene = scene

    def run(self):
        from granrheo.dem.simulation import RunStopped

        raise RunStopped("stub: run.max_steps = 1 reached")


def run_cli(argv):
    from granrheo import cli

    err = io.StringIO()
    out = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = cli.main(argv)
    return rc, err.getvalue()


@FUZZ
@given(set_strings())
def test_command_line_bad_sets(sets):
    import granrheo.dem.simulation as simulation

    saved = simulation.Simulation
    simulation.Simulation = _StubSimulation
    try:
        with tempfile.TemporaryDirectory() as tmp:
            argv = ["run", str(BASE_PATH), "--out", str(Path(tmp) / "out"), "--quiet"]
            argv += [f"--set={s}" for s in sets]  # (a value starting with '-' is argparse's business)
            rc, err = run_cli(argv)
    finally:
        simulation.Simulation = saved
    lines = err.strip().splitlines()
    assert rc in (2, 3), (rc, err)
    assert len(lines) == 1, err
    if rc == 2:
        assert lines[0].startswith("granrheo run: error: ")
        assert str(BASE_PATH) in lines[0] or "--set" in lines[0], lines[0]
    else:
        assert "stub" in lines[0]


def test_command_line_files(tmp_path):
    cases = {
        "missing": (tmp_path / "nope.toml", "no such file"),
        "folder": (tmp_path, "is a folder"),
    }
    junk = tmp_path / "junk.toml"
    junk.write_text("[material\nkappa = 1")
    cases["junk"] = (junk, "not valid TOML")
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    cases["binary"] = (binary, "not a text file")
    typo = tmp_path / "typo.toml"
    typo.write_text(BASE_PATH.read_text().replace("kappa =", "kapa ="))
    cases["typo"] = (typo, "did you mean material.kappa")
    for name, (path, match) in cases.items():
        rc, err = run_cli(["run", str(path), "--quiet", "--out", str(tmp_path / name)])
        assert rc == 2, (name, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and match in lines[0] and str(path) in lines[0], (name, err)
    rc, err = run_cli(["run", str(BASE_PATH), "--strain", "nan", "--quiet"])
    assert rc == 2 and "run.strain" in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------- consistency checks
SMALL = ["geometry.L=10", "geometry.n=120", "measure.exclude=2"]


@pytest.mark.parametrize("sets,match", [
    (["geometry.n=100"], r"geometry: the gap at solid fraction 0\.8 is about 2\.49 d .*raise geometry\.n to >= 604"),
    (["geometry.walls=base", "geometry.gravity=1", "drive.I=0", "geometry.n=100"], r"layer depth"),
    (["material.e=0.001"], r"run\.dt_over_tau_c = 0\.02 is too large for material\.e = 0\.001.*<= 0\.0144"),
    (["material.e=0.01", "run.integrator=gear"], r"gear.*run\.dt_over_tau_c <= 0\.0152"),
    (["run.dt_over_tau_c=0.25"], r"run\.dt_over_tau_c = 0\.25 is out of range \[0\.0001, 0\.2\]"),
    (["run.dt_over_tau_c=0.03", "grains.polydispersity=0.9"],
     r"too large for grains\.polydispersity = 0\.9: the smallest grains .*<= 0\.025"),
    (["material.kappa=20"], r"material\.kappa = 20 is too soft.*>= 30"),
    (["material.e=1", "material.mu=0"], r"e = 1 with mu = 0 dissipates no energy"),
    (["drive.V=1"], r"give drive\.I .* or drive\.V .*not both"),
    (["geometry.walls=base", "geometry.gravity=1", "drive.I=0", "drive.V=1"], r"drive\.V: geometry\.walls = 'base'"),
    (["geometry.walls=none", "drive.I=0", "drive.pressure_control=true"], r"drive\.pressure_control = true"),
    (["geometry.H=20"], r"give geometry\.n .* or geometry\.H .*not both"),
    (["geometry.L=4", "grains.polydispersity=0.9"], r"geometry\.L = 4 is too short.*>= 4\.1"),
    (["run.max_transient_strain=1"], r"run\.max_transient_strain = 1 is below run\.transient_strain = 2"),
    (["run.target_error=0.01", "run.max_strain=5"], r"run\.max_strain = 5 is below run\.strain = 10"),
    (["run.max_steps=10000"] + SMALL, r"run\.max_steps = 10000 cannot finish.*needs at least"),
    (['name="../x"'], r"name = '\.\./x': a scene name must be a plain file name"),
    (["material.kapa=1"], r"unknown key material\.kapa \(did you mean material\.kappa\?\)"),
    (["materail.e=0.5"], r"unknown table \[materail\] \(did you mean material\?\)"),
    (["run.integrator=Gear"], r"did you mean gear"),
    (["material.e=1.5"], r"material\.e = 1\.5 is out of range \(0, 1\]"),
    (["material.mu=nan"], r"material\.mu: must be finite, got nan"),
    (["geometry.n=1.5"], r"geometry\.n: expected an integer, got 1\.5"),
    (["material.mu=true"], r"material\.mu: expected a number, got true"),
    (["material={}", "material.e={a=1}"], r"material\.e: expected a number, got a table"),
    (["grains=3"], r"grains must be a table"),
    (["material.kappa=" + "9" * 400], r"material\.kappa: must be finite"),
    (["geometry.n=10000000"], r"geometry\.n = 10000000 is out of range \[0, 2000000\]"),
])
def test_consistency_checks_name_key_and_remedy(sets, match):
    with pytest.raises(ConfigError, match=match) as exc:
        load_scene(BASE_PATH, sets)
    check_error(exc.value, str(BASE_PATH))


def test_checks_pass_the_shipped_scenes_and_the_small_cell():
    for path in sorted((ROOT / "dem").glob("*.toml")):
        check_scene(load_scene(path))
    check_scene(load_scene(BASE_PATH, SMALL + ["run.max_steps=6000000", "material.e=0.01", "drive.I=0.3"]))
    # energy-conserving grains without walls (a gas in a periodic box) stay allowed
    check_scene(load_scene(BASE_PATH, ["geometry.walls=none", "drive.I=0", "material.e=1", "material.mu=0"]))
