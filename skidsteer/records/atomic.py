"""Files written whole or not at all: a temporary name beside the target, renamed onto it when
complete, removed on any failure (Ctrl-C included), so the old file at the target survives."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_target(final: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield ``STEM.partial.SUFFIX`` beside ``final`` (the suffix kept: matplotlib and numpy
    choose the format by it); on leaving the block it replaces ``final``, or is removed."""
    final = Path(final)
    tmp = final.with_name(f"{final.stem}.partial{final.suffix}")
    try:
        yield tmp
        os.replace(tmp, final)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
