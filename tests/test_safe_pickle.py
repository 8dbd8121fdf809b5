"""The restricted unpickler reads plain data and numpy arrays and refuses anything that runs code."""

import os
import pickle

import numpy as np
import pytest

from extlearn.common.errors import ExtlearnError
from extlearn.common.safe_pickle import load_pickle


class _Exploit:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.unit
def test_refuses_a_pickle_that_would_run_code(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps([{"sentence": "hi"}, _Exploit(marker)]))
    with pytest.raises(ExtlearnError, match="evil.pkl.*refused global"):
        load_pickle(path)
    assert not marker.exists()


@pytest.mark.unit
def test_refuses_builtins_eval(tmp_path):
    path = tmp_path / "eval.pkl"
    path.write_bytes(b"cbuiltins\neval\n(V1+1\ntR.")
    with pytest.raises(ExtlearnError, match="builtins.eval"):
        load_pickle(path)


@pytest.mark.unit
def test_reads_plain_data_and_arrays(tmp_path):
    obj = {"a": [1, 2.5, "x", None, True], "arr": np.arange(6, dtype=np.int16).reshape(2, 3), "s": np.float32(1.5)}
    path = tmp_path / "ok.pkl"
    for protocol in (2, 4):
        path.write_bytes(pickle.dumps(obj, protocol=protocol))
        back = load_pickle(path)
        assert back["a"] == obj["a"] and back["s"] == 1.5
        np.testing.assert_array_equal(back["arr"], obj["arr"])


@pytest.mark.unit
def test_truncated_pickle(tmp_path):
    path = tmp_path / "cut.pkl"
    path.write_bytes(pickle.dumps({"k": list(range(100))})[:20])
    with pytest.raises(ExtlearnError, match="cut.pkl"):
        load_pickle(path)


def test_reads_learn_instruction_file(learn_dir):
    data = load_pickle(learn_dir / "test_lang_data.pkl")
    assert len(data) == 45 and isinstance(data[0]["onehot"], list)
