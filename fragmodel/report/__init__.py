"""Presentation: the study's figures (:mod:`fragmodel.report.figures`) and its HTML page.

matplotlib is imported here and in :mod:`fragmodel.plots` only (object-oriented API, no pyplot);
the physics packages never import it, so ``import fragmodel.ensemble`` stays light.
"""
