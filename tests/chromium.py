"""Debian's Chromium, the only browser the tests drive, and how they start it.

The flags are the product's own (``arena study rehearse`` starts its pages with them), so
the tests and the rehearsal drive one browser the same way.
"""

from tournament.rehearsal import CHROMIUM, CHROMIUM_ARGS

__all__ = ["CHROMIUM", "CHROMIUM_ARGS"]
