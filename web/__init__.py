"""The browser client (``web/static``, served by the match server) and the viser viewer.

``STATIC_DIR`` is what the server mounts at ``/``; ``web.viewer`` is the
spectator that ``arena view`` runs.
"""

from __future__ import annotations

from pathlib import Path

STATIC_DIR = Path(__file__).resolve().parent / "static"
