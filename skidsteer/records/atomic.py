"""Files written whole or not at all: a temporary name beside the target, unique to the writer,
renamed onto the target when complete and removed on any failure (Ctrl-C and SIGTERM
included), so the old file at the target survives and two writers to one target never mix
their bytes: the target is always one writer's complete file, the last to finish."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: The mode a plain ``open(path, "w")`` would give (mkstemp's files are private, 0600).
FILE_MODE = 0o666 & ~_umask()


def partial_name(final: Path, *, keep_suffix: bool = True) -> Path:
    """Create an empty temporary file beside ``final`` and return its name:
    ``.STEM.XXXXXXXX.partial.SUFFIX`` (``keep_suffix``: matplotlib and numpy choose the format
    by it) or ``.NAME.XXXXXXXX.partial``. The random part makes it this writer's alone."""
    if keep_suffix:
        prefix, suffix = f".{final.stem}.", f".partial{final.suffix}"
    else:
        prefix, suffix = f".{final.name}.", ".partial"
    fd, name = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=final.parent or ".")
    try:
        os.fchmod(fd, FILE_MODE)
    finally:
        os.close(fd)
    return Path(name)


@contextmanager
def atomic_target(final: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary name beside ``final`` (:func:`partial_name`, the suffix kept); on
    leaving the block it replaces ``final``, or is removed."""
    final = Path(final)
    tmp = partial_name(final)
    try:
        yield tmp
        os.replace(tmp, final)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
