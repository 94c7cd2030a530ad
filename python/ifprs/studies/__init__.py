"""The study library: what every study and benchmark script shares.

- :mod:`ifprs.studies.docs`: the docs-section writer (replace one ``## heading``
  section of a Markdown file) and the provenance of a table (commit, CPU model).
- :mod:`ifprs.studies.record`: the committed record of a sweep study (summary rows
  and per-case series under ``studies/results/<study>/``).
- :mod:`ifprs.studies.pareto`: error against cost within a family of settings, the
  Pareto front, the run-to-run noise floor and the settings found dominated (the
  speed-against-accuracy study, whose findings ``ifprs info`` ships).

Scripts under ``scripts/`` and ``benches/`` are thin command lines over this
library and the engine; every function here writes only where its caller says.
"""
