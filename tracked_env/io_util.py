"""Atomic file writes: a reader sees the old complete file or the new complete file, never half of one."""
from __future__ import annotations

import os
import tempfile


def atomic_write_text(path: str, text: str) -> None:
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_savefig(fig, path, dpi: int = 100):
    """Save a matplotlib figure as PNG atomically; returns the path."""
    from pathlib import Path
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(".tmp-" + path.name)
    fig.savefig(tmp, dpi=dpi, format="png")
    os.replace(tmp, path)
    return path


def atomic_savez(path, compressed: bool = False, **arrays) -> None:
    """``numpy.savez`` (or ``savez_compressed``) to ``path`` atomically, fsynced before the rename."""
    import numpy as np
    from pathlib import Path
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(".tmp-" + path.name)
    with open(tmp, "wb") as f:
        (np.savez_compressed if compressed else np.savez)(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_npz(path, what: str) -> dict:
    """Every array of an ``.npz`` without unpickling (``allow_pickle=False``); ValueError naming ``what`` when
    the file is missing, truncated, not an npz, or holds pickled objects."""
    import numpy as np
    from pathlib import Path
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{what} file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as e:  # zipfile.BadZipFile, EOFError, ValueError (pickled content) ...
        raise ValueError(f"{what} file {str(path)!r} could not be read as .npz ({type(e).__name__}: {e})") from None
