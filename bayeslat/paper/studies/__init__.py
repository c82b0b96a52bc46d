"""The studies that reproduce the paper, one module each.

Every module has ``run(out_dir, fast=False) -> dict``: it writes its tables (CSV), figures
(PNG), ``result.json`` and ``report.md`` into ``out_dir`` and returns what it wrote
(:class:`bayeslat.paper.studies.kit.Study` collects it). ``fast`` is the CI smoke size:
every study runs, the numbers are not the reproduction. Run them with ``bayeslat study
NAME`` (:mod:`bayeslat.paper.runner`); ``bayeslat list studies`` names them.
"""
