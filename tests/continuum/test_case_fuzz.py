"""Property tests: random and malformed case tables, LAW.json objects and files give a clean one-line
ConfigError (naming the file and the key) or a valid solve, never another exception."""

import copy
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from granrheo.cli import main
from granrheo.config import ConfigError
from granrheo.continuum.cases import FLOWS, Case, build_case, load_case
from granrheo.continuum.law import SolverLaw, load_solver_law
from granrheo.continuum.solve import make_solver_law

ROOT = Path(__file__).resolve().parents[2]
CASES = ROOT / "continuum"
REFERENCE_LAW = json.loads((CASES / "laws" / "reference_law.json").read_text())

SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
#: examples of the solve tests (raise it for a longer search: GRANRHEO_FUZZ_SOLVES=500)
SOLVES = int(os.environ.get("GRANRHEO_FUZZ_SOLVES", "25"))

# ----------------------------------------------------------------------------- strategies
scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.integers(),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.sampled_from([0, -1, 0.0, -0.0, 1e-300, 1e300, float("nan"), float("inf"), -float("inf"), "", "1.0", "abc"]),
)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                         st.dictionaries(st.text(max_size=8), inner, max_size=3)),
                      max_leaves=6)
bad_values = st.one_of(
    st.sampled_from([float("nan"), float("inf"), -float("inf"), "abc", "", True, [1, 2], {"x": 1}, None, -1.0,
                     -1e300, 1e300, 0]),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6))


def one_line(exc: BaseException) -> str:
    msg = str(exc)
    assert msg and "\n" not in msg and len(msg) < 400, msg
    return msg


def shipped_tables():
    import tomllib

    out = {}
    for f in sorted(CASES.glob("*.toml")):
        with open(f, "rb") as fh:
            out[f.stem] = tomllib.load(fh)
    return out


SHIPPED = shipped_tables()


def mutate(table: dict, data) -> tuple[dict, str, object]:
    """Replace, delete or add one key somewhere in the table; returns (table, dotted key, new value)."""
    t = copy.deepcopy(table)
    sections = [k for k, v in t.items() if isinstance(v, dict)] + ["mesh", "solver", "density"]
    sec = data.draw(st.sampled_from(sections), label="section")
    sub = t.setdefault(sec, {})
    if not isinstance(sub, dict):
        return t, sec, sub
    action = data.draw(st.sampled_from(["replace", "delete", "add"]), label="action")
    keys = list(sub)
    if action == "replace" and keys:
        k = data.draw(st.sampled_from(keys), label="key")
        sub[k] = data.draw(bad_values, label="value")
        return t, f"{sec}.{k}", sub[k]
    if action == "delete" and keys:
        k = data.draw(st.sampled_from(keys), label="key")
        del sub[k]
        return t, f"{sec}.{k}", None
    k = data.draw(st.text(min_size=1, max_size=8), label="new key")
    sub[k] = data.draw(values, label="value")
    return t, f"{sec}.{k}", sub[k]


# ----------------------------------------------------------------------------- load_case
@settings(max_examples=150, **SETTINGS)
@given(st.dictionaries(st.text(max_size=8), values, max_size=5))
def test_random_tables(table):
    try:
        case = load_case(table)
    except ConfigError as exc:
        assert one_line(exc).startswith("case:")
    else:
        assert isinstance(case, Case)


@settings(max_examples=150, **SETTINGS)
@given(st.sampled_from(sorted(FLOWS)), st.dictionaries(st.sampled_from(
    ["H", "V", "W", "L", "depth", "P_wall", "gravity", "angle_deg", "amplitude", "bump_height", "bump_width"]),
    values, max_size=4), st.dictionaries(st.sampled_from(["density", "mesh", "solver", "name"]), values, max_size=2))
def test_random_values_of_known_keys(kind, flow, rest):
    table = {"flow": {"kind": kind, **flow}, **rest}
    try:
        case = load_case(table)
    except ConfigError as exc:
        one_line(exc)
    else:
        assert case.kind == kind


@settings(max_examples=200, **SETTINGS)
@given(st.sampled_from(sorted(SHIPPED)), st.data())
def test_mutated_shipped_cases(name, data):
    table, key, value = mutate(SHIPPED[name], data)
    try:
        case = load_case(table)
    except ConfigError as exc:
        msg = one_line(exc)
        assert msg.startswith("case:")
        bad_number = isinstance(value, float) and not math.isfinite(value)
        if bad_number or isinstance(value, (list, dict)) and not key.endswith(".kind"):
            assert key.split(".")[-1] in msg or key.split(".")[0] in msg, (key, msg)
    else:
        assert isinstance(case, Case)
        # a valid value where it belongs: the number is finite
        if isinstance(value, float):
            assert math.isfinite(value)


@pytest.mark.parametrize("key,value,words", [
    ("flow.angle_deg", float("nan"), ["flow.angle_deg", "finite"]),
    ("flow.angle_deg", -3.0, ["flow.angle_deg", "(0, 90)"]),
    ("flow.depth", "thirty", ["flow.depth", "number"]),
    ("flow.depth", 0.0, ["flow.depth", "0"]),
    ("flow.gravity", -1.0, ["flow.gravity"]),
    ("mesh.n", 0, ["mesh.n"]),
    ("mesh.n", 2.5, ["mesh.n", "integer"]),
    ("mesh.order", 3, ["mesh.order", "1, 2"]),
    ("mesh.grading", "smooth", ["mesh.grading", "'uniform', 'graded'"]),
    ("density.mode", "dense", ["density.mode", "'constant', 'dilatancy'"]),
    ("density.nu", 1.5, ["density.nu", "1"]),
    ("solver.delta", -1e-9, ["solver.delta"]),
    ("solver.delta_factor", 1.0, ["solver.delta_factor", "(0, 1)"]),
    ("solver.bogus", 1, ["solver.bogus", "known"]),
])
def test_messages_name_the_file_key_and_range(tmp_path, key, value, words):
    sec, k = key.split(".")
    table = copy.deepcopy(SHIPPED["inclined_plane"])
    table.setdefault(sec, {})[k] = value
    path = tmp_path / "case.toml"
    path.write_text(to_toml(table))
    with pytest.raises(ConfigError) as info:
        load_case(path)
    msg = one_line(info.value)
    assert msg.startswith(str(path))
    for w in words:
        assert w in msg, (w, msg)


def test_structural_errors():
    for table, words in [
        ([1, 2], ["expected a table"]),
        ({}, ["[flow] is missing"]),
        ({"flow": 3}, ["[flow] must be a table"]),
        ({"flow": {"kind": ["plane_shear"]}}, ["flow.kind", "choose one of"]),
        ({"flow": {"kind": "plane_shar"}}, ["flow.kind", "plane_shear"]),
        ({"flow": {"kind": "plane_shear"}, "mesh": [1]}, ["[mesh] must be a table"]),
        ({"flow": {"kind": "plane_shear"}, "meshes": {}}, ["unknown table [meshes]"]),
        ({"flow": {"kind": "manufactured"}, "mesh": {"n": 1000}}, ["mesh.n", "at most"]),
        ({"flow": {"kind": "shear_bump", "H": 5.0, "bump_height": 6.0}}, ["flow.bump_height", "flow.H"]),
        ({"flow": {"kind": "strip_plane_shear"}, "density": {"mode": "dilatancy"}}, ["density.mode"]),
        ({"flow": {"kind": "plane_shear"}, "name": 3}, ["name must be a string"]),
    ]:
        with pytest.raises(ConfigError) as info:
            build_case(table, source="c.toml")
        msg = one_line(info.value)
        assert msg.startswith("c.toml")
        for w in words:
            assert w in msg, (w, msg)


# ----------------------------------------------------------------------------- the law loader
def mutate_law(d: dict, data) -> tuple[dict, str, object]:
    t = copy.deepcopy(d)
    sec = data.draw(st.sampled_from(["friction", "dilatancy", "material", None]), label="law section")
    if sec is None:
        k = data.draw(st.sampled_from(["friction", "dilatancy", "material", "I_definition", "source"]))
        action = data.draw(st.sampled_from(["replace", "delete"]))
        if action == "delete":
            t.pop(k, None)
            return t, k, None
        t[k] = data.draw(bad_values)
        return t, k, t[k]
    sub = t[sec]
    k = data.draw(st.sampled_from(sorted(sub) + ["extra"]))
    action = data.draw(st.sampled_from(["replace", "delete"]))
    if action == "delete":
        sub.pop(k, None)
        return t, f"{sec}.{k}", None
    sub[k] = data.draw(bad_values)
    return t, f"{sec}.{k}", sub[k]


@settings(max_examples=200, **SETTINGS)
@given(st.data())
def test_mutated_laws(data):
    law, key, value = mutate_law(REFERENCE_LAW, data)
    try:
        slaw = load_solver_law(law, source="L.json")
    except ConfigError as exc:
        msg = one_line(exc)
        assert msg.startswith("L.json")
    else:
        assert isinstance(slaw, SolverLaw)
        assert math.isfinite(slaw.grain_density) and slaw.grain_density > 0
        assert 0 <= slaw.mu_s < slaw.mu_2
        if key in ("friction.mu_s", "friction.mu_2", "friction.I_0", "material.grain_density", "dilatancy.nu_max",
                   "dilatancy.a") and value is not None:
            assert isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@settings(max_examples=60, **SETTINGS)
@given(values)
def test_random_law_objects(obj):
    try:
        load_solver_law(obj, source=None if isinstance(obj, str) else "L.json")
    except ConfigError as exc:  # a string is a path: the message names it
        assert one_line(exc).startswith(obj if isinstance(obj, str) else "L.json")


@pytest.mark.parametrize("edit,words", [
    (lambda d: d["friction"].pop("mu_2"), ["L.json", "friction.mu_2", "missing"]),
    (lambda d: d["friction"].update(form="exponential"), ["L.json", "friction.form", "saturating"]),
    (lambda d: d["friction"].update(I_0=-0.4), ["L.json", "friction.I_0", "> 0"]),
    (lambda d: d["friction"].update(mu_s=float("nan")), ["L.json", "friction.mu_s"]),
    (lambda d: d["dilatancy"].update(nu_max=1.2), ["L.json", "dilatancy.nu_max", "(0, 1]"]),
    (lambda d: d["material"].pop("grain_density"), ["L.json", "material.grain_density", "missing"]),
    (lambda d: d["material"].update(grain_density="heavy"), ["L.json", "material.grain_density"]),
    (lambda d: d["material"].update(grain_density=-1.0), ["L.json", "material.grain_density", "> 0"]),
    (lambda d: d.update(I_definition="gamma_dot*d*sqrt(rho_s/P)"), ["L.json", "I_definition", "not known"]),
])
def test_law_messages(edit, words):
    d = copy.deepcopy(REFERENCE_LAW)
    edit(d)
    with pytest.raises(ConfigError) as info:
        load_solver_law(d, source="L.json")
    msg = one_line(info.value)
    for w in words:
        assert w in msg, (w, msg)


def test_law_missing_what_the_case_needs():
    d = copy.deepcopy(REFERENCE_LAW)
    del d["dilatancy"]
    case = load_case({"flow": {"kind": "inclined_plane"}, "density": {"mode": "dilatancy"}})
    with pytest.raises(ConfigError) as info:
        make_solver_law(d, case)
    msg = one_line(info.value)
    assert "dilatancy is missing" in msg and "density.mode" in msg
    assert make_solver_law(d, load_case({"flow": {"kind": "inclined_plane"}})).dilatancy is None


# ----------------------------------------------------------------------------- granrheo solve
def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v if x is not None and not isinstance(x, dict)) + "]"
    raise TypeError(type(v))


def to_toml(table: dict) -> str:
    """A small TOML writer for case tables (scalars, lists and one level of sub-tables)."""
    lines = []
    for k, v in table.items():
        if not isinstance(v, dict) and v is not None:
            lines.append(f"{json.dumps(k)} = {_toml_value(v)}")
    for k, v in table.items():
        if isinstance(v, dict):
            lines.append(f"[{json.dumps(k)}]")
            for kk, vv in v.items():
                if vv is None:
                    continue
                if isinstance(vv, dict):
                    vv = {a: b for a, b in vv.items() if b is not None and not isinstance(b, dict)}
                    inner = ", ".join(f"{json.dumps(a)} = {_toml_value(b)}" for a, b in vv.items())
                    lines.append(f"{json.dumps(kk)} = {{{inner}}}")
                else:
                    lines.append(f"{json.dumps(kk)} = {_toml_value(vv)}")
    return "\n".join(lines) + "\n"


layer_flows = st.sampled_from(["plane_shear", "shear_gravity", "inclined_plane", "vertical_chute"])


@st.composite
def layer_cases(draw):
    """Plausible layer-flow cases (small meshes) with random loadings: a solve or a clean refusal."""
    kind = draw(layer_flows)
    pos = st.floats(1e-3, 1e3)
    flow = {"kind": kind}
    if kind in ("plane_shear", "shear_gravity"):
        flow.update(H=draw(st.floats(1.0, 200.0)), V=draw(pos), P_wall=draw(pos))
        if kind == "shear_gravity":
            flow["gravity"] = draw(st.floats(0.0, 10.0))
    elif kind == "inclined_plane":
        flow.update(depth=draw(st.floats(1.0, 200.0)), angle_deg=draw(st.floats(0.5, 89.5)),
                    gravity=draw(st.floats(1e-2, 10.0)))
    else:
        flow.update(W=draw(st.floats(1.0, 200.0)), P_wall=draw(pos), gravity=draw(st.floats(1e-3, 10.0)))
    density = draw(st.sampled_from([{"mode": "constant", "nu": 0.8}, {"mode": "dilatancy"}]))
    mesh = {"n": draw(st.sampled_from([4, 5, 16, 32, 48])), "order": draw(st.sampled_from([1, 2])),
            "grading": draw(st.sampled_from(["uniform", "graded"]))}
    solver = {"delta": draw(st.sampled_from([1e-4, 1e-7, 1e-9]))}
    return {"name": "fuzz", "flow": flow, "density": density, "mesh": mesh, "solver": solver}


@settings(max_examples=SOLVES, **SETTINGS)
@given(layer_cases(), st.data())
def test_cli_solve_random_layer_cases(tmp_path_factory, table, data):
    tmp = tmp_path_factory.mktemp("fuzz")
    if data.draw(st.booleans(), label="mutate"):
        table, _, _ = mutate(table, data)
    law = copy.deepcopy(REFERENCE_LAW)
    if data.draw(st.integers(0, 3), label="mutate law") == 0:
        law, _, _ = mutate_law(law, data)
    case_path, law_path, out = tmp / "case.toml", tmp / "law.json", tmp / "out"
    try:
        case_path.write_text(to_toml(table))
        law_path.write_text(json.dumps(law))
    except (TypeError, ValueError):
        assume(False)  # not expressible as TOML/JSON
    rc = main(["solve", str(case_path), "--law", str(law_path), "--out", str(out), "--quiet"])
    assert rc in (0, 2)
    if rc == 0:
        sol = json.loads((out / "solution.json").read_text())
        prof = np.load(out / "profiles.npz")
        assert np.all(np.isfinite(prof["u"])) and np.all(np.isfinite(prof["P"]))
        # a converged solve: Newton iterated, its total is the sum of the continuation steps, the last
        # correction met solver.rtol (or the round-off exits, which allow 10 sqrt(rtol)), the residual is finite
        steps = sum(d.get("iterations", 0) for d in sol["continuation"])
        assert sol["iterations"] == steps and steps >= 1
        assert sol["correction"] <= 10 * math.sqrt(sol["case"]["solver"]["rtol"]) and math.isfinite(sol["residual"])
        # every warning is one line, and the regularisation that was used is recorded
        assert all("\n" not in w for w in sol["warnings"]) and 0 < sol["delta"] <= sol["case"]["solver"]["delta"]
        err = sol.get("error", {})
        mesh = sol["case"]["mesh"]
        if err.get("u_max_rel") is not None:  # a converged solve is close to the exact solution
            # on fitted P2 meshes, up to the creep of the rigid zones (its a posteriori estimate; uniform or
            # coarse meshes may not resolve a shear zone at all: 2 elements cannot hold a plug and two zones)
            if mesh["n"] >= 32 and mesh["order"] == 2 and mesh["grading"] == "graded":
                assert err["u_max_rel"] < 1e-2 + 2.0 * sol["creep_rel"], err
        elif err:  # a layer at rest: u is the creep of the regularisation only, and the solve says so
            assert sol["u_max"] == 0.0 or any(w.startswith("the layer is at rest") for w in sol["warnings"]), sol


def test_cli_solve_malformed_files(tmp_path, capsys):
    law_path = tmp_path / "law.json"
    law_path.write_text(json.dumps(REFERENCE_LAW))
    good = tmp_path / "good.toml"
    good.write_text(to_toml(SHIPPED["plane_shear"]))
    cases = {"syntax.toml": "[flow\nkind = ", "binary.toml": None, "empty.toml": "", "list.toml": "flow = [1, 2]\n"}
    for name, text in cases.items():
        p = tmp_path / name
        if text is None:
            p.write_bytes(b"\xff\xfe\x00garbage")
        else:
            p.write_text(text)
        assert main(["solve", str(p), "--law", str(law_path), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and str(p) in err, err
    for text in ("{", "[1, 2]", '{"friction": 3}', "", "null"):
        law_path.write_text(text)
        assert main(["solve", str(good), "--law", str(law_path), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and str(law_path) in err, err
    assert main(["solve", str(good), "--law", str(tmp_path / "missing.json"), "--out", str(tmp_path / "o")]) == 2
    assert main(["solve", str(tmp_path / "missing.toml"), "--law", str(law_path), "--out", str(tmp_path / "o")]) == 2
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert main(["solve", str(good), "--law", str(tmp_path / "law.json"), "--out", str(a_file)]) == 2
    assert "--out" in capsys.readouterr().err
