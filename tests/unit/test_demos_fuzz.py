"""Fuzzing the demonstrations loader: whatever the file holds, it loads a valid dataset or
refuses with a UserError, never another exception."""

from __future__ import annotations

import io
import json
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from bcgail.data.demonstrations import ARRAY_KEYS, Demonstrations, load_demos, validate
from bcgail.errors import UserError

DTYPES = st.sampled_from([np.float32, np.float64, np.int64, np.int32, np.bool_, np.uint8])
ARRAYS = hnp.arrays(DTYPES, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5))
META = st.one_of(
    st.just({"format": "bcgail.demos", "version": 1, "env_id": "Pendulum-v1",
             "observation_space": {"type": "Box", "shape": [3]},
             "action_space": {"type": "Box", "shape": [1]}}),
    st.dictionaries(st.sampled_from(["format", "version", "env_id", "observation_space",
                                     "action_space"]),
                    st.one_of(st.none(), st.integers(), st.text(max_size=5),
                              st.lists(st.integers(), max_size=3)), max_size=5))


def load_bytes(data: bytes) -> Demonstrations | None:
    """Load ``data`` as a demos file: the dataset, checked consistent, or None if it was
    refused with a :class:`UserError` (any other exception fails the test)."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "x.npz"
        path.write_bytes(data)
        try:
            demos = load_demos(path)
        except UserError:
            return None
        validate(demos)  # anything accepted must be consistent
        return demos


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arrays=st.dictionaries(st.sampled_from([*ARRAY_KEYS, "metadata", "other"]), ARRAYS,
                              max_size=7), meta=META, use_meta=st.booleans())
def test_random_arrays_load_or_refuse_cleanly(arrays: dict, meta: dict, use_meta: bool) -> None:
    if use_meta:
        arrays["metadata"] = np.array(json.dumps(meta))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    load_bytes(buf.getvalue())


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=512))
def test_random_bytes_are_refused(data: bytes) -> None:
    assert load_bytes(data) is None


@settings(max_examples=300, deadline=None)
@given(st.integers(min_value=0, max_value=5000), st.integers(min_value=0, max_value=255),
       st.booleans())
def test_flipped_bytes_of_a_valid_file_load_or_refuse(position: int, value: int,
                                                      compressed: bool) -> None:
    obs = np.zeros((6, 3), np.float32)
    arrays = {"observations": obs, "actions": np.zeros((6, 1), np.float32),
              "episode_lengths": np.array([2, 4]), "episode_returns": np.zeros(2),
              "episode_terminated": np.zeros(2, bool),
              "metadata": np.array(json.dumps({
                  "format": "bcgail.demos", "version": 1, "env_id": "Pendulum-v1",
                  "observation_space": {"type": "Box", "shape": [3]},
                  "action_space": {"type": "Box", "shape": [1]}}))}
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **arrays)
    data = bytearray(buf.getvalue())
    data[position % len(data)] = value
    load_bytes(bytes(data))
