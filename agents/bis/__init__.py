"""Bayesian Interaction Shaping (Valtazanos and Ramamoorthy, AAMAS 2013).

- ``demonstrations``: recorded trials of a striker (section 3.2), from traces,
  trace files, SQLite records or the shipped default set.
- ``tactics``: segmentation of the inputs into tactics (equation 1).
- ``regions``: complete-linkage clustering into shaping regions (equation 2)
  and the target regions (equation 15).
- ``templates``: the learned regions and tactics, and their versioned file.
- ``shaping``: the online algorithm (equations 3 to 14, Algorithm 1), pure numpy.
- ``agent``: the ``bis`` striker that plays it.
"""
