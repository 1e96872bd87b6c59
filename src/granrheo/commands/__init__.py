"""The ``granrheo`` subcommands, one module each, all in one shape (DESIGN.md: parse -> call -> report).

Each module has

* ``add_parser(subparsers)``: its options and help, ``set_defaults(func=run)``;
* ``run(args) -> int``: turn the command-line strings into Python values, call
  the library function named in the module docstring (the public API of
  docs/api.md), print what happened, return the exit code.

Modules here import only :mod:`argparse` at the top, so that ``granrheo --help``
and the parsing of any command load nothing heavy; the library (numpy, numba,
scipy, scikit-fem, ...) is imported inside ``run``. Bad input is raised as
:class:`granrheo.config.ConfigError` and printed as one line by ``granrheo.cli``.
"""

from __future__ import annotations

#: subcommand -> module (in the order of ``granrheo --help``)
COMMANDS = {
    "run": "granrheo.commands.run",
    "sweep": "granrheo.commands.sweep",
    "fit": "granrheo.commands.fit",
    "solve": "granrheo.commands.solve",
    "compare": "granrheo.commands.compare",
    "pipeline": "granrheo.commands.pipeline",
    "export": "granrheo.commands.export",
    "measure": "granrheo.commands.measure",
}


def add_run_options(p) -> None:
    """The options shared by ``run`` and ``sweep`` that set scene keys: ``--set``, ``--strain``, ``--seed``."""
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key (dotted; repeatable), e.g. --set drive.I=0.05 --set material.mu=0")
    p.add_argument("--strain", type=float, help="averaged strain (run.strain)")
    p.add_argument("--seed", type=int, help="random seed (run.seed)")


def scene_overrides(args) -> list[str]:
    """``--set`` plus the shortcuts (``--strain``, ``--seed``, ``--target-error``) as ``KEY=VALUE`` strings.

    ``--target-error`` without ``--strain`` or ``--set run.strain=...`` also sets ``run.strain = 0``: the
    target alone sets how long the run averages (docs/uncertainty.md)."""
    sets = list(args.sets)
    for option, key in (("strain", "run.strain"), ("seed", "run.seed"), ("target_error", "run.target_error")):
        value = getattr(args, option, None)
        if value is not None:
            sets.append(f"{key}={value}")
    if (getattr(args, "target_error", None) is not None and getattr(args, "strain", None) is None
            and not any(s.replace(" ", "").startswith("run.strain=") for s in args.sets)):
        sets.append("run.strain=0")
    return sets
