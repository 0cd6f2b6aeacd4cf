"""The observer's gain by pole placement, scipy's ``place_poles`` remembered on disk.

``place_poles`` (Kautz, Nichols and Van Dooren's robust assignment with Tits and Yang's update)
lives in ``scipy.signal``, whose import costs about a second: more than a whole run. A run
builds the same few observer designs every time (one per bank point and side, for the
parameters at hand), so each gain is computed once and kept, keyed on the exact bytes of its
problem (the matrices, the target poles) and on the build (scipy's and numpy's versions, the
platform), in ``__pycache__`` beside this file, as numba keeps its compiled code, and read
back bit for bit. A file is written under a temporary name and renamed, so a reader never sees
half of one; where nothing can be written the gain is computed each time.
"""

from __future__ import annotations

import hashlib
import os
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np

#: Where the gains are kept (one ``.npy`` per problem).
CACHE_DIR = Path(__file__).resolve().parent / "__pycache__" / "observer-gains"


def _key(a: np.ndarray, c: np.ndarray, poles: np.ndarray) -> str:
    import scipy

    build = f"{scipy.__version__} {np.__version__} {sys.platform} {platform.machine()}"
    h = hashlib.sha256(build.encode())
    for m in (a, c, poles):
        h.update(repr((m.dtype.str, m.shape)).encode())
        h.update(np.ascontiguousarray(m).tobytes())
    return h.hexdigest()


def observer_gain(a: np.ndarray, c: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """L such that the eigenvalues of A - L C are ``poles``: by duality the transpose of
    ``place_poles(A^T, C^T, poles).gain_matrix``. Its ``ValueError`` (poles it cannot place)
    passes through; nothing is kept then."""
    a, c = np.asarray(a, dtype=float), np.asarray(c, dtype=float)
    poles = np.asarray(poles)
    path = CACHE_DIR / f"{_key(a, c, poles)}.npy"
    try:
        kept = np.load(path, allow_pickle=False)
        if kept.shape == (a.shape[0], c.shape[0]) and kept.dtype == np.float64:
            return kept
    except (OSError, ValueError):  # not kept yet, or unreadable: compute it
        pass
    from scipy.signal import place_poles

    gain = np.ascontiguousarray(place_poles(a.T, c.T, poles).gain_matrix.T)
    tmp = None
    try:
        CACHE_DIR.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=CACHE_DIR, suffix=".partial")
        with os.fdopen(fd, "wb") as f:
            np.save(f, gain, allow_pickle=False)
        os.replace(tmp, path)
    except OSError:  # a read-only install: computed each time
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
    return gain
