"""Loading pickles without running code from them.

A pickle can call any importable function while it loads. The data files this project reads
(LEARN's annotation pickles, the human demo) only ever hold plain containers, strings,
numbers and numpy arrays, so the unpickler below resolves exactly the few globals numpy
needs to rebuild an array and refuses everything else.
"""

from __future__ import annotations

import codecs
import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import read_bounded

# (module, name) pairs a numpy array or scalar pickle refers to, across numpy 1.x and 2.x.
_ALLOWED = {
    ("numpy.core.multiarray", "_reconstruct"): np._core.multiarray._reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): np._core.multiarray._reconstruct,
    ("numpy.core.multiarray", "scalar"): np._core.multiarray.scalar,
    ("numpy._core.multiarray", "scalar"): np._core.multiarray.scalar,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    # Protocol-2 pickles spell bytes as _codecs.encode(text, "latin1"): a pure function.
    ("_codecs", "encode"): codecs.encode,
}


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(f"refused global {module}.{name}") from None


MAX_PICKLE_BYTES = 1 << 30  # the human demo is 53 MB; LEARN's instruction file 0.2 MB


def load_pickle(path: str | Path, encoding: str = "latin1") -> Any:
    """Load a pickle that may hold only containers, strings, numbers and numpy arrays.

    ``encoding="latin1"`` reads Python 2 pickles of numpy arrays correctly. Any other type,
    or a damaged file, raises :class:`ExtlearnError` naming the file.
    """
    path = Path(path)
    data = read_bounded(path, MAX_PICKLE_BYTES, "a pickle")  # a regular file: /dev/zero is refused, not read
    try:
        return _RestrictedUnpickler(io.BytesIO(data), encoding=encoding).load()
    except pickle.UnpicklingError as e:
        raise ExtlearnError(f"{path}: not a plain-data pickle ({e})") from None
    except (EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError, RecursionError) as e:
        raise ExtlearnError(f"{path}: damaged or truncated pickle ({type(e).__name__}: {e})") from None
