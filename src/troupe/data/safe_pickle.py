"""Reading pickles from the internet without running the code they may carry.

Dataset pickles (AIOZ-GDance, AIST++) hold plain containers, numbers, strings and
numpy arrays. :func:`load` resolves only the globals those need and refuses any
other (``os.system``, ``builtins.eval``, ...), so a crafted file cannot execute.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path

from troupe.errors import TroupeError

#: (module, name) pairs a numpy-array pickle may reference.
ALLOWED_GLOBALS: frozenset[tuple[str, str]] = frozenset(
    {
        ("numpy.core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "scalar"),
        ("numpy._core.multiarray", "scalar"),
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
        ("collections", "OrderedDict"),
        ("builtins", "set"),
        ("builtins", "frozenset"),
        ("builtins", "slice"),
        ("builtins", "complex"),
    }
)


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):  # noqa: D102 - pickle API
        if (module, name) not in ALLOWED_GLOBALS:
            raise pickle.UnpicklingError(f"refused to load {module}.{name}")
        return super().find_class(module, name)


def loads(data: bytes, source: str = "<bytes>"):
    """Unpickle ``data`` allowing only plain data and numpy arrays.

    Raises TroupeError naming ``source`` when the pickle is corrupt or references
    anything else.
    """
    try:
        return _RestrictedUnpickler(io.BytesIO(data)).load()
    except pickle.UnpicklingError as exc:
        raise TroupeError(f"{source}: not a plain-data pickle ({exc}); refusing to load it") from None
    except Exception as exc:  # noqa: BLE001 - damaged bytes make the unpickler raise almost anything
        raise TroupeError(f"{source}: corrupt or truncated pickle ({type(exc).__name__})") from None


def load(path: str | Path):
    """Unpickle the file at ``path`` safely (see :func:`loads`)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise TroupeError(f"cannot read {path}: {exc.strerror}") from None
    return loads(data, str(path))
