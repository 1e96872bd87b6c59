"""``granrheo export lammps SCENE.toml --out DIR``: a LAMMPS deck of a scene (library:
:func:`granrheo.export_lammps`, docs/dem.md "LAMMPS")."""

from __future__ import annotations

from . import add_run_options, scene_overrides


def add_parser(sub):
    p = sub.add_parser("export", help="a LAMMPS deck of a scene (our prepared packing, the closest LAMMPS model)",
                       description="Prepare the scene's packing with our engine and write a LAMMPS deck: "
                                   "in.granrheo (its header lists every difference from our model), "
                                   "data.granrheo and scene.toml (for granrheo measure).")
    p.add_argument("code", choices=("lammps",), help="the target code")
    p.add_argument("scene", help="scene file, e.g. dem/plane_shear.toml")
    add_run_options(p)
    p.add_argument("--out", required=True, help="output folder of the deck")
    p.add_argument("--tile", type=int, default=1, metavar="K",
                   help="repeat the prepared periodic cell K times along x (a K times longer cell, e.g. for MPI "
                        "runs; docs/scale.md)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from ..interop.lammps import export_lammps

    res = export_lammps(args.scene, args.out, sets=scene_overrides(args), tile=args.tile)
    print(f"LAMMPS deck of {res['atoms']} grains; differences from our model (also in the header of "
          f"{res['input']}):")
    for d in res["differences"]:
        print(f"  - {d}")
    print(f"wrote {res['dir']}")
    return 0
