"""Tournaments: every striker against every keeper, in sets with fixed seeds.

``plan`` (spec, seeds, the set as the unit of work), ``play`` (one set in a
worker), ``records`` (SQLite), ``runner`` (local processes or Ray), ``stats``
(Wilson intervals, Bradley-Terry ratings), ``results`` (the JSON forms),
``report`` (markdown and plots) and ``paper`` (the paper's Table 1, figures 7
and 8).
"""
