"""The continuum stage: a case (``continuum/*.toml``) and a law (LAW.json) -> a solution folder.

``granrheo.continuum.solve.solve_case`` is ``granrheo solve`` (docs/continuum.md). Nothing is
imported with the package itself (scikit-fem and scipy load with the solver modules).
"""
