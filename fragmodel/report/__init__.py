"""Presentation of a study: its figures (:mod:`fragmodel.report.figures`, drawn through
:mod:`fragmodel.plots`) and its self-contained HTML page (:mod:`fragmodel.report.page`).

matplotlib is imported here and in :mod:`fragmodel.plots` only (object-oriented API, no pyplot);
the physics packages never import it, so ``import fragmodel.ensemble`` stays light.
:mod:`fragmodel.report.page` itself needs no matplotlib (it embeds PNG files already written).
"""
