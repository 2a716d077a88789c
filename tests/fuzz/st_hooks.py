"""Schemathesis hooks for the REST fuzz runs (``SCHEMATHESIS_HOOKS=tests.fuzz.st_hooks``).

A match the fuzzer creates is ended at once: two agent seats in realtime would
otherwise tick until their set is over (up to 1000 trials), and a run creates
dozens. The match stays readable (ended matches linger, then come from the records).
"""

from __future__ import annotations

import os
from typing import Any

import httpx
import schemathesis

BASE_URL_ENV = "ARENA_FUZZ_URL"


@schemathesis.hook
def after_call(context: Any, case: Any, response: Any) -> None:
    if case.operation.method.upper() != "POST" or case.operation.path != "/api/matches":
        return
    if response.status_code != 201:
        return
    match_id = response.json()["id"]
    httpx.post(f"{os.environ[BASE_URL_ENV]}/api/matches/{match_id}/end", timeout=10)
