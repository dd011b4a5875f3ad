"""Arrays derived from a SUMO network, cached as ``<net>.<kind>.npz`` where the program owns the
folder.

Parsing a region-scale network takes seconds (sumolib: 2.3 s for NYC, 6.8 s for the Bay Area).
A built-in network's caches lie beside it; a user's own network is never written beside: its
caches go to its region's folder, and a network of no region is not cached
(:func:`atnp_sumo.maps.regions.cache_folder`). A cache is keyed by the network file's SHA-256
and the query that made it, so it can never describe another network; an unreadable cache is
rebuilt, and a folder that cannot be written just means no cache.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from atnp_sumo.errors import InputError
from atnp_sumo.maps.regions import cache_folder


def network_digest(net_path: Path) -> str:
    return hashlib.sha256(Path(net_path).read_bytes()).hexdigest()


def cached_arrays(net_path: Path, kind: str, query: str,
                  build: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """``build()``'s arrays for this network and ``query``, from the cache when it holds them."""
    net_path = Path(net_path)
    folder = cache_folder(net_path)
    if folder is None:  # a network of nobody's region: read, never written beside
        return _built(build, net_path)
    key = f"{network_digest(net_path)}|{query}"
    cache = folder / f"{net_path.name}.{kind}.npz"
    if cache.is_file():
        try:
            with np.load(cache, allow_pickle=False) as data:
                if str(data["key"]) == key:
                    return {name: data[name] for name in data.files if name != "key"}
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
            pass  # rebuilt below
    arrays = _built(build, net_path)
    # a temporary file of this writer's own: processes building the same cache at once (two
    # test workers, two runs of a sweep) each rename a whole file over it, never half of one
    tmp = None
    try:
        fd, name = tempfile.mkstemp(dir=cache.parent, prefix=f".{cache.name}.", suffix=".tmp")
        tmp = Path(name)
        with os.fdopen(fd, "wb") as out:
            np.savez_compressed(out, key=key, **arrays)
        tmp.replace(cache)
    except OSError:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
    return arrays


def _built(build, net_path: Path) -> dict[str, np.ndarray]:
    try:
        return build()
    except (OSError, EOFError, zlib.error, ET.ParseError, StopIteration) as exc:
        # truncated, not gzip, not XML: one line naming the file, not a parser's traceback
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"not a readable SUMO network ({detail}); rebuild it: python -m "
                         "atnp_sumo.build REGION", file=net_path) from None


def pack_lines(lines: list[np.ndarray]) -> dict[str, np.ndarray]:
    """Polylines as two arrays (``counts``, ``points``), for :func:`cached_arrays`."""
    return {"counts": np.array([len(p) for p in lines], dtype=np.int64),
            "points": np.concatenate(lines) if lines else np.zeros((0, 2))}


def unpack_lines(arrays: dict[str, np.ndarray]) -> list[np.ndarray]:
    return np.split(arrays["points"], np.cumsum(arrays["counts"])[:-1]) if len(
        arrays["counts"]) else []
