"""Output folders, checked before any compute: a folder a run may write into, or a one-line
``ValueError`` saying why not (a file is in the way, a parent is a file, it cannot be
written, or it holds an earlier run that only ``--overwrite`` may replace)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def check_out(out: str | Path, option: str = "--out", replace: bool = False) -> Path:
    """Raise ``ValueError`` unless ``out`` is, or can be made, a writable folder; a non-empty
    folder is refused unless ``replace`` (``--overwrite``/``--resume``). Writes nothing."""
    out = Path(out)
    shown = f"{option} {str(out)!r}"
    if out.exists() and not out.is_dir():
        raise ValueError(f"{shown}: is a file, not a folder; choose a folder")
    existing = out
    while not existing.exists():
        if existing.is_symlink():
            raise ValueError(f"{shown}: {str(existing)!r} is a broken link")
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"{shown}: {str(existing)!r} is a file, so no folder can be made under it")
    try:  # the only reliable test (root passes os.access everywhere, /proc refuses even root)
        os.rmdir(tempfile.mkdtemp(prefix=".jaxquad-probe-", dir=existing))
    except OSError as error:
        raise ValueError(f"{shown}: cannot write into {str(existing)!r} ({error.strerror})") from None
    if existing == out and not replace and any(out.iterdir()):
        raise ValueError(f"{shown}: holds files of an earlier run; pass --overwrite to replace them or choose another")
    return out
