"""A content-addressed JSON cache on disk, for results that are slow to compute and depend only
on a file's bytes (a stand file's cross-validated fit takes ~1 s; the cache makes loading a
vehicle cheap). Keyed by SHA-256 of the inputs, so an edited file is never served a stale entry.

Location: ``$ZGTOOL_CACHE_DIR``, else ``$XDG_CACHE_HOME/zgtool``, else ``~/.cache/zgtool``.
``ZGTOOL_CACHE_DIR=off`` disables it. A cache that cannot be read or written is skipped: it is
an optimisation, never a source of errors."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Callable

from zgtool.io.atomic import write_json


def cache_dir() -> Path | None:
    env = os.environ.get("ZGTOOL_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "none") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "zgtool"


def content_key(*parts: bytes | str) -> str:
    h = hashlib.sha256()
    for p in parts:
        b = p.encode("utf-8") if isinstance(p, str) else p
        h.update(len(b).to_bytes(8, "little"))
        h.update(b)
    return h.hexdigest()


def cached_json(kind: str, key: str, compute: Callable[[], dict]) -> dict:
    """``compute()``'s JSON-able dict, from ``<cache>/<kind>/<key>.json`` when present."""
    root = cache_dir()
    path = None if root is None else root / kind / f"{key}.json"
    if path is not None:
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            pass
    value = compute()
    if path is not None:
        try:
            write_json(path, value)
        except (OSError, TypeError, ValueError):
            pass
    return value
