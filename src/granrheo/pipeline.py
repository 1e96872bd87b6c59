"""``granrheo pipeline --preset quick|paper [--out DIR]``: the main job, end to end.

1. **sweep**: plane shear of the reference material at the preset's inertial numbers (``granrheo sweep``,
   parallel, resumable; with ``--neighbour-start`` a point starts from the steady state of a finished
   slower neighbour: ``run_sweep(neighbour_start=True)``) -> ``OUT/sweep/sweep.json``;
2. **fit**: the laws with uncertainties and the figures (``granrheo fit``) -> ``OUT/sweep/LAW.json``,
   ``OUT/sweep/figures/``;
3. **solve**: every shipped layer-flow case of ``continuum/`` with the fitted law -> ``OUT/solve/<case>/``;
4. **flows**: the DEM scenes with gravity (inclined plane, shear with gravity, vertical chute) at the
   preset's sizes -> ``OUT/flows/<scene>/`` (resumable like the sweep points); they run in the sweep's
   pool of workers (``run_sweep(extra=..., extra_last=True)``): the points end before the last flows,
   and the costliest flows start among the points where that ends the DEM earlier
   (``granrheo.sweep.plan_order``), so that no core idles; ``times_s``: ``dem`` the wall time of that
   shared stage, ``sweep`` and ``flows`` the seconds from its start to the end of the last point and of
   the last flow (as collected by the sweep); steps 2 and 3 start as soon as the last sweep point is
   done, and the comparison of each flow that ends after them (local model) as soon as it ends, in a
   thread of the main process, while the pool runs on (``run_sweep(on_points_done=...)``;
   ``stages_during_dem`` in pipeline.json);
5. **compare**: each flow against the continuum case set up from its own parameters -> ``OUT/compare/<scene>/``;
   with ``model = "nonlocal"`` (``granrheo pipeline --model nonlocal``) the nonlocal amplitude A is first
   fitted (``granrheo fit --nonlocal``) on the preset's ``nonlocal_fit`` flows into
   ``OUT/sweep/LAW_nonlocal.json``, and every flow is compared with local mu(I) and the nonlocal model
   side by side (the report says which flows A was fitted on: the others are predictions);
6. **report**: ``OUT/report.md`` (laws, figures, comparison table, timings) and ``OUT/pipeline.json``.

Rerunning the same command resumes: finished sweep points and flows are kept, the cheap stages are
redone. A stage that fails for one item (a sweep point or a flow that stops, a fit without enough
usable points, a case with no steady flow for the fitted law) is a *problem*: it is listed in
``state["problems"]`` and under "Problems" in the report, and does not stop the others (``granrheo
pipeline`` then exits with 1). A result that ran but may be wrong (a continuum solve outside the law's
well-posed or calibrated I range, a large regularisation error, a DEM flow that did not reach a steady
state) is a *warning*: listed in ``state["warnings"]``, under "Warnings" in the report and in the
tables beside the result it concerns.

The command is ``granrheo.commands.pipeline``; this module is the library function ``run_pipeline``
and the report.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from . import presets as PR
from .config import ConfigError, load_json
from .io import atomic_write_bytes, write_json
from .report import extrapolation, fit_table, percent, solution_warnings, value_with_error

#: shipped continuum cases solved in step 3 (the 2D cases are verified by their own tests)
LAYER_CASES = ("plane_shear", "shear_gravity", "inclined_plane", "vertical_chute")

#: the main process's work after the sweep points in particle-steps, which the sweep's order counts as a
#: process sharing the cores with the workers (``run_sweep(points_done_cost=...)``): 10 CPU-s of the quick
#: preset (the fit 5.8, nearly all its eight figures; the four solves 1.2; the three comparisons 3.1;
#: granrheo 0.1.0, 2026-12-17, ``python benchmarks/pipeline_stages.py OUT``) at 2.5e7 particle-steps per
#: second
STAGES_COST = 10.0 * 2.5e7


def _say(quiet, msg):
    if not quiet:
        print(msg, flush=True)


def run_pipeline(preset_name: str = "quick", out=None, workers=None, dask=None, quiet=True,
                 model: str = "local", neighbour_start: bool | None = None) -> dict:
    """The stages of the module docstring; returns the content of pipeline.json. ``neighbour_start``
    (default: the preset's, off for both shipped presets, whose results must not depend on the order in
    which points finish; ``granrheo pipeline --neighbour-start`` turns it on): a sweep point starts from the steady state of a finished slower neighbour
    (``run_sweep(neighbour_start=True)``) instead of a preparation."""
    from .sweep import flow_regime, run_sweep, sweep_points

    if model not in ("local", "nonlocal"):
        raise ConfigError(f"--model {model!r}: choose local or nonlocal")
    pr = PR.preset(preset_name)
    out = Path(out) if out else Path("runs") / f"pipeline-{pr.name}"
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    times, problems, warnings = {}, [], []
    state = {"preset": pr.name, "description": pr.description, "out": str(out), "times_s": times,
             "problems": problems, "warnings": warnings, "model": model}

    # bad input fails here, before any run: every scene of the preset is loaded and validated
    from .dem.scene import load_scene

    flow_scenes = {name: load_scene(PR.scene_path(f"{name}.toml"), list(sets)) for name, sets in pr.flows.items()}

    # 1. sweep, with the gravity flows of step 4 in the same pool (no core idles while a flow runs after
    # the sweep), started after the points; the fit and the solves run as soon as the last sweep point is
    # done and each flow is compared as soon as it ends (local model), while the pool still runs flows
    t0 = time.perf_counter()
    _say(quiet, f"[1/5] sweep: {pr.sweep_scene} at I = {', '.join(map(str, pr.I))}, and the DEM flows "
                f"{', '.join(flow_scenes)} in the same pool")
    stages = {"law": None, "fit_problems": [], "solve_problems": [], "comps": {}, "compare_problems": {}}
    state.update(law=None, fit_table=[], fit_notes=[], figures=[])

    def fit_and_solve():
        t1 = time.perf_counter()
        _say(quiet, "[2/5] fit")
        stages["law"] = _fit_stage(pr, out, state, stages["fit_problems"])
        times["fit"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        _say(quiet, "[3/5] solve the shipped continuum cases")
        state["solves"] = _solve_stage(out, stages["law"], stages["solve_problems"], warnings)
        times["solve"] = time.perf_counter() - t1

    def compare_now(name):
        if stages["law"] is not None:
            t1 = time.perf_counter()
            _compare_flow(name, out, stages["law"], "local", stages["comps"], stages["compare_problems"])
            times["compare"] = times.get("compare", 0.0) + time.perf_counter() - t1

    # the hooks hand their stage to one background thread (in order: the fit and the solves, then each
    # flow's comparison), so that the sweep's loop goes on handing tasks to the workers meanwhile
    background = ThreadPoolExecutor(1, thread_name_prefix="granrheo-stages")
    jobs, ended = [], []

    def points_done():
        stages["during_dem"] = True
        jobs.append(background.submit(fit_and_solve))
        for name in ended:   # the flows that ended before the points
            jobs.append(background.submit(compare_now, name))

    def flow_done(name, outcome):
        if model == "local" and outcome[0] == "ok":
            if stages.get("during_dem"):
                jobs.append(background.submit(compare_now, name))
            else:
                ended.append(name)

    try:
        res = run_sweep(PR.scene_path(pr.sweep_scene), sweep_points(I=list(pr.I)), out / "sweep",
                        workers=workers, dask=dask, quiet=quiet, sets=list(pr.sweep_sets),
                        extra={name: (scene, out / "flows" / name) for name, scene in flow_scenes.items()},
                        neighbour_start=pr.neighbour_start if neighbour_start is None else bool(neighbour_start),
                        on_points_done=points_done, on_extra_done=flow_done, extra_last=True,
                        points_done_cost=STAGES_COST)
        times["dem"] = time.perf_counter() - t0
    except BaseException:   # an interrupted sweep: the running stage ends, the queued ones are dropped
        background.shutdown(wait=True, cancel_futures=True)
        raise
    background.shutdown(wait=True)
    for job in jobs:
        job.result()   # an exception of a stage is raised here, as if it had run after the sweep
    for f in res.failures:
        problems.append(f"sweep point {f['folder']}: {f['reason']}")
    points_end = [res.finish_s[p.name] for p in res.points if p.name in res.finish_s]
    flows_end = [res.finish_s[n] for n in flow_scenes if n in res.finish_s]
    times["sweep"] = max(points_end, default=0.0)
    times["flows"] = max(flows_end, default=0.0)
    state["sweep"] = {"points": len(res.points), "finished": len(res.summaries), "skipped": res.skipped,
                      "failures": res.failures, "regime": flow_regime(res.summaries),
                      "neighbour_started": res.neighbour_started}

    # 2. fit and 3. solve, unless they ran while the flows did
    state["stages_during_dem"] = bool(stages.get("during_dem"))
    if "fit" not in times:
        fit_and_solve()
    law_path = stages["law"]
    problems.extend(stages["fit_problems"] + stages["solve_problems"])

    # 4. DEM flows with gravity: run in step 1's pool
    flows = {}
    for name in flow_scenes:
        status = res.extra.get(name, ("failed", "not run"))
        if status[0] == "ok":
            s = status[1]
            flows[name] = {"ok": True, "how": status[2], "steady": s["steady"], "n": s["n"],
                           "wall_time_s": s["wall_time_s"]}
            if not s["steady"]:
                warnings.append(f"flow {name}: no steady state detected; its averages and the comparison "
                                "include a transient")
        else:
            flows[name] = {"ok": False, "reason": status[1]}
            problems.append(f"flow {name}: {status[1]}")
    state["flows"] = flows

    # 5. compare (the flows not compared yet)
    t0 = time.perf_counter()
    _say(quiet, "[5/5] compare")
    cmp_law = law_path
    if model == "nonlocal" and law_path is not None:
        cmp_law = _fit_nonlocal(pr, out, law_path, flows, state, problems)
    comps, cmp_problems = stages["comps"], stages["compare_problems"]
    for name, f in flows.items():
        if f["ok"] and law_path is not None and name not in comps:
            _compare_flow(name, out, cmp_law, model if cmp_law is not None else "local", comps, cmp_problems)
    # in the order of the flows, whichever finished first
    comps = {name: comps[name] for name in flows if name in comps}
    problems.extend(cmp_problems[name] for name in flows if name in cmp_problems)
    for c in comps.values():
        if c["ok"]:
            warnings.extend(f"compare {c['flow']} (continuum): {w}" for w in c["warnings"])
    times["compare"] = times.get("compare", 0.0) + time.perf_counter() - t0
    state["comparisons"] = comps
    times["total"] = time.perf_counter() - t_all
    state["law_content"] = load_json(law_path) if law_path is not None else {}
    write_json(out / "pipeline.json", state)
    atomic_write_bytes(out / "report.md", render_report(state).encode())
    return state


def _fit_stage(pr, out: Path, state: dict, problems: list) -> Path | None:
    """Step 2: ``granrheo fit`` of OUT/sweep; the path of LAW.json, or None (a problem) without a fit."""
    from .fit.calibrate import calibrate

    try:
        fit = calibrate(out / "sweep", law=pr.fit_law, include_unsteady=pr.fit_include_unsteady)
    except ConfigError as exc:  # too few usable points: report it, run the flows, skip what needs a law
        problems.append(f"fit: {exc}")
        return None
    law_path = Path(fit["path"])
    state["law"] = str(law_path)
    state["fit_table"] = fit_table(fit["result"])
    state["fit_notes"] = list(fit["notes"])
    state["figures"] = [str(Path(f).relative_to(out)) for f in fit["figures"] if str(f).endswith(".png")]
    c = fit["result"].comparison
    if c:
        state["form_comparison"] = (f"{c['preferred']} preferred (delta BIC = {c['delta_bic']:.1f}, "
                                    f"{c['evidence']})")
    return law_path


def _solve_stage(out: Path, law_path: Path | None, problems: list, warnings: list) -> dict:
    """Step 3: every shipped layer case of ``continuum/`` with the fitted law (none without a law)."""
    from .continuum.solve import solve_case

    solves = {}
    for name in (LAYER_CASES if law_path is not None else ()):
        case = PR.resource_dir("continuum") / f"{name}.toml"
        try:
            sol = solve_case(case, law_path, (), out / "solve" / name)
        except (ConfigError, RuntimeError) as exc:
            solves[name] = {"ok": False, "reason": str(exc).splitlines()[0]}
            problems.append(f"solve {name}: {solves[name]['reason']}")
            continue
        solves[name] = {"ok": True, "iterations": sol["iterations"], "wall_time_s": sol["wall_time_s"],
                        "error": sol.get("error", {}), "u_max": sol["u_max"], **solution_flags(sol)}
        warnings.extend(f"solve {name}: {w}" for w in solves[name]["warnings"])
    return solves


def _compare_flow(name: str, out: Path, law, model: str, comps: dict, problems: dict) -> None:
    """Step 5 for one flow: OUT/compare/<name>, its entry in ``comps`` (a problem in ``problems[name]``)."""
    from .compare import predict_and_compare

    try:
        r = predict_and_compare(out / "flows" / name, law, out / "compare" / name, model=model)
    except (ConfigError, RuntimeError) as exc:
        comps[name] = {"ok": False, "reason": str(exc).splitlines()[0]}
        problems[name] = f"compare {name}: {comps[name]['reason']}"
        return
    sol = load_json(Path(r["continuum_run"]) / "solution.json")
    c = {"ok": True, "flow": name, "errors": r["errors"], "errors_no_slip": r["errors_no_slip"],
         "geometry": r["geometry"], "zones": r["zones"]["local_y"], "dem_u_error_scale": r["dem_u_error_scale"],
         **solution_flags(sol)}
    if r.get("nonlocal_model"):
        c["nonlocal_errors"] = r["nonlocal_model"]["errors"]
        c["warnings"] = list(c["warnings"]) + [f"nonlocal solve: {w}" for w in r["nonlocal_model"]["warnings"]]
    comps[name] = c


def _fit_nonlocal(pr, out: Path, law_path: Path, flows: dict, state: dict, problems: list):
    """Fit A on the preset's ``nonlocal_fit`` flows into OUT/sweep/LAW_nonlocal.json; its path, or None
    (a problem) when the fit cannot be made."""
    from .fit.nonlocal_fit import fit_nonlocal, nonlocal_block, write_law

    names = [n for n in pr.nonlocal_fit if flows.get(n, {}).get("ok")]
    state["nonlocal_fit"] = {"flows": names}
    if not names:
        problems.append(f"nonlocal fit: none of the flows {', '.join(pr.nonlocal_fit)} finished")
        return None
    try:
        res = fit_nonlocal([str(out / "flows" / n) for n in names], law_path)
    except (ConfigError, RuntimeError) as exc:
        problems.append(f"nonlocal fit: {str(exc).splitlines()[0]}")
        return None
    block = nonlocal_block(res, f"granrheo pipeline --preset {pr.name} --model nonlocal")
    path = write_law(law_path, block, out / "sweep" / "LAW_nonlocal.json")
    state["nonlocal_fit"].update({"A": res["A"], "A_err": res["A_err"], "chi2_dof": res["chi2_dof"],
                                  "law": str(path)})
    return path


def solution_flags(sol: dict) -> dict:
    """What the report shows of a continuum solution's trust: its warnings and extrapolation fractions.

    ``{"warnings": [...], "extrapolation": {"ill_posed_fraction", "outside_I_range_fraction",
    "ill_posed_everywhere"}}`` (the fractions are None when solution.json does not record them).
    """
    ext = extrapolation(sol)
    return {"warnings": solution_warnings(sol),
            "extrapolation": {k: ext.get(k) for k in ("ill_posed_fraction", "outside_I_range_fraction",
                                                      "ill_posed_everywhere")}}


# --------------------------------------------------------------------------- report
def _extrapolation_cell(rec: dict) -> str:
    """The report's extrapolation column: ``ill-posed 12.0 %, outside I range 3.1 %``, ``ill-posed
    everywhere``, ``none`` (both fractions zero) or ``n/a`` (solution.json records neither)."""
    ext = rec.get("extrapolation") or {}
    if ext.get("ill_posed_everywhere"):
        return "ill-posed everywhere"
    ill, out = ext.get("ill_posed_fraction"), ext.get("outside_I_range_fraction")
    if ill is None and out is None:
        return "n/a"
    parts = []
    if ill:
        parts.append(f"ill-posed {percent(ill)}")
    if out:
        parts.append(f"outside I range {percent(out)}")
    return ", ".join(parts) or "none"


def _warning_cell(rec: dict) -> str:
    return "; ".join(rec.get("warnings") or ()) or "none"


def _outcome(st: dict) -> str:
    n_p, n_w = len(st["problems"]), len(st.get("warnings", []))
    if n_p:
        return f"{n_p} problem(s), {n_w} warning(s)"
    return "every stage ran clean" + (f", {n_w} warning(s)" if n_w else ", no warnings")


def _section(title: str, items: list[str], intro: str = "") -> list[str]:
    if not items:
        return []
    return [f"## {title}", ""] + ([intro, ""] if intro else []) + [f"- {p}" for p in items] + [""]


def render_report(st: dict) -> str:
    from .sweep import regime_lines

    law = st["law_content"]
    dem = st["times_s"].get("dem", st["times_s"]["sweep"] + st["times_s"]["flows"])
    L = [f"# granrheo pipeline report: preset `{st['preset']}`", "",
         f"{st['description']}.", "",
         f"Total wall time **{st['times_s']['total']:.0f} s** (DEM {dem:.0f} s: the sweep "
         f"points and the gravity flows in one pool, the last point done at {st['times_s']['sweep']:.0f} s, "
         f"the last flow at {st['times_s']['flows']:.0f} s; fit {st['times_s']['fit']:.0f} s, solves "
         f"{st['times_s']['solve']:.1f} s, comparisons {st['times_s']['compare']:.1f} s"
         + ("; the fit, the solves and the comparisons of the flows ran while the pool "
            "still ran flows" if st.get("stages_during_dem") else "") + ").", ""]
    L += [f"Outcome: **{_outcome(st)}**.", ""]
    L += _section("Problems", st["problems"], "A stage could not produce its result for these items "
                  "(`granrheo pipeline` exits with 1):")
    L += _section("Warnings", st.get("warnings", []), "These results were produced but may be wrong; "
                  "each is also shown beside its result below:")
    # laws
    if not law:
        L += ["## Laws fitted to the plane-shear sweep", "", "No law: the fit failed (see Problems); the "
              "continuum solves and the comparisons were skipped.", ""]
        return "\n".join(L) + "\n" + _flows_only(st)
    L += ["## Laws fitted to the plane-shear sweep", "",
          f"LAW.json: `{Path(st['law']).name}` in `sweep/`; points: {st['sweep']['finished']} of "
          f"{st['sweep']['points']}.", ""]
    if st["sweep"].get("regime"):
        L += ["Flow regime of the sweep: " + "; ".join(regime_lines(st["sweep"]["regime"])) + ".", ""]
    rows = [("dilatancy", "nu = nu_max - a I", ("nu_max", "a")),
            ("friction", "saturating mu(I)" if law["friction"]["form"] == "saturating" else "mu = mu_min + b I",
             ("mu_s", "mu_2", "I_0") if law["friction"]["form"] == "saturating" else ("mu_min", "b")),
            ("friction_linear", "mu = mu_min + b I", ("mu_min", "b"))]
    L += ["| law | form | parameters | I range |", "| --- | --- | --- | --- |"]
    for key, form, names in rows:
        d = law.get(key)
        if not d:
            continue
        params = ", ".join(f"{n} = {value_with_error(d.get(n), d.get(n + '_err'), digits=4)}"
                           for n in names if n in d)
        rng = d.get("I_range") or [None, None]
        rng_s = " – ".join("∞" if v is None else f"{v:.3g}" for v in rng)
        L.append(f"| {key} | {form} | {params} | {rng_s} |")
    L.append("")
    if st.get("form_comparison"):
        L += [f"Friction forms: {st['form_comparison']}.", ""]
    L += ["Full fit table (`granrheo fit`):", "", "```"] + st["fit_table"] + ["```", ""]
    if st["fit_notes"]:
        L += [f"- {n}" for n in st["fit_notes"]] + [""]
    if st["figures"]:
        L += ["### Figures", ""] + [f"![{Path(f).stem}]({f})" for f in st["figures"]] + [""]
    # solves
    L += ["## Shipped continuum cases with the fitted law", "",
          "*Extrapolation* is the fraction of the layer outside the law's well-posed range and outside the "
          "I range it was calibrated on (solution.json, `extrapolation`).", "",
          "| case | outcome | Newton iterations | wall time | max error of u vs exact | extrapolation | warnings |",
          "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, s in st["solves"].items():
        if s["ok"]:
            err = s["error"].get("u_max_rel")
            L.append(f"| {name} | converged | {s['iterations']} | {s['wall_time_s']:.3f} s | "
                     f"{'n/a' if err is None else f'{err:.2g}'} | {_extrapolation_cell(s)} | {_warning_cell(s)} |")
        else:
            L.append(f"| {name} | {s['reason']} | | | | | |")
    L.append("")
    # comparisons
    L += ["## DEM flows with gravity against the continuum prediction", "",
          "The continuum case of each flow is set up from the DEM run itself (angle, mass per length, "
          "wall pressure, wall speed; see `granrheo.compare`). Velocity errors are relative to the DEM's "
          "largest velocity, slip-corrected (the continuum is shifted by the DEM's wall slip); *local* is "
          "the zone where the fitted local law should apply (mu_s < S/P < mu_2, I in the fitted range, "
          "away from walls and the surface), *nonlocal* the rest of the layer.", "",
          "| flow | steady | DEM wall time | u local L2 / max | u nonlocal L2 / max | u local no-slip L2 | "
          "nu local L2 | nu nonlocal L2 | DEM u error (median) | continuum extrapolation |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, f in st["flows"].items():
        c = st["comparisons"].get(name)
        if not f["ok"]:
            L.append(f"| {name} | failed: {f['reason']} | | | | | | | | |")
            continue
        if not c or not c["ok"]:
            L.append(f"| {name} | {f['steady']} | {f['wall_time_s']:.0f} s | "
                     f"{'comparison failed: ' + c['reason'] if c else ''} | | | | | | |")
            continue
        e = c["errors"]
        L.append(f"| [{name}](compare/{name}/comparison.png) | {f['steady']} | {f['wall_time_s']:.0f} s | "
                 f"{percent(e['u']['local']['l2_rel'])} / {percent(e['u']['local']['max_rel'])} | "
                 f"{percent(e['u']['nonlocal']['l2_rel'])} / {percent(e['u']['nonlocal']['max_rel'])} | "
                 f"{percent(c['errors_no_slip']['u']['local']['l2_rel'])} | "
                 f"{value_with_error(e['nu']['local']['l2_rel'], digits=2)} | "
                 f"{value_with_error(e['nu']['nonlocal']['l2_rel'], digits=2)} | "
                 f"{percent(c['dem_u_error_scale'])} | {_extrapolation_cell(c)} |")
    L.append("")
    flagged = [(name, c["warnings"]) for name, c in st["comparisons"].items() if c.get("ok") and c["warnings"]]
    if flagged:
        L += ["Warnings of the continuum solves of these comparisons:", ""]
        L += [f"- {name}: {w}" for name, ws in flagged for w in ws] + [""]
    if st.get("model") == "nonlocal":
        L += _nonlocal_section(st)
    for name, c in st["comparisons"].items():
        if c.get("ok"):
            L += [f"![{name}](compare/{name}/comparison.png)", ""]
    return "\n".join(L) + "\n"


def _nonlocal_section(st: dict) -> list[str]:
    """The local and the nonlocal prediction of every flow side by side (whole layer and both zones)."""
    nf = st.get("nonlocal_fit") or {}
    L = ["## Local mu(I) and nonlocal fluidity side by side", ""]
    if nf.get("A") is None:
        return L + ["No nonlocal amplitude could be fitted (see Problems).", ""]
    L += [f"Nonlocal amplitude A = {value_with_error(nf['A'], nf['A_err'])} (Kamrin-Henann form, zero-flux "
          f"walls), fitted by `granrheo fit --nonlocal` on: {', '.join(nf['flows'])} (chi2/dof "
          f"{nf['chi2_dof']:.3g}); `sweep/LAW_nonlocal.json`. The other flows are predictions.", "",
          "| flow | A fitted on it | u whole layer L2 / max, local | nonlocal | u local zone L2, local | nonlocal | "
          "u nonlocal zone L2, local | nonlocal |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, c in st["comparisons"].items():
        if not c.get("ok") or "nonlocal_errors" not in c:
            continue
        a, b = c["errors"]["u"], c["nonlocal_errors"]["u"]
        L.append(f"| {name} | {'yes' if name in nf['flows'] else 'no'} | "
                 f"{percent(a['all']['l2_rel'])} / {percent(a['all']['max_rel'])} | "
                 f"{percent(b['all']['l2_rel'])} / {percent(b['all']['max_rel'])} | "
                 f"{percent(a['local']['l2_rel'])} | {percent(b['local']['l2_rel'])} | "
                 f"{percent(a['nonlocal']['l2_rel'])} | {percent(b['nonlocal']['l2_rel'])} |")
    return L + [""]


def _flows_only(st: dict) -> str:
    L = ["## DEM flows with gravity", "", "| flow | outcome | steady | DEM wall time |", "| --- | --- | --- | --- |"]
    for name, f in st["flows"].items():
        if f["ok"]:
            L.append(f"| {name} | finished | {f['steady']} | {f['wall_time_s']:.0f} s |")
        else:
            L.append(f"| {name} | {f['reason']} | | |")
    return "\n".join(L) + "\n"
