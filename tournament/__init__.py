"""Tournaments: every striker against every keeper, in sets with fixed seeds.

``plan`` (spec, seeds, the set as the unit of work), ``sets`` (one set in a
worker), ``store`` (SQLite), ``runner`` (local processes or Ray), ``ratings``
(Wilson intervals, Bradley-Terry ratings), ``results`` (the JSON forms),
``markdown`` (the report and its plots), ``paper`` (the paper's Table 1, figures 7
and 8) and ``learning`` (the learning-effect experiment).
"""
