"""numpy arrays to and from the proto's ``Tensor`` (raw little-endian bytes + shape + dtype)."""

from __future__ import annotations

import math

import numpy as np

from vacm.env.v1 import env_service_pb2 as pb

_TO_PROTO = {
    np.dtype(np.uint8): pb.DTYPE_UINT8,
    np.dtype(np.float32): pb.DTYPE_FLOAT32,
    np.dtype(np.float64): pb.DTYPE_FLOAT64,
    np.dtype(np.int32): pb.DTYPE_INT32,
    np.dtype(np.int64): pb.DTYPE_INT64,
    np.dtype(np.bool_): pb.DTYPE_BOOL,
}
_FROM_PROTO = {code: dtype.newbyteorder("<") for dtype, code in _TO_PROTO.items()}


class TensorError(ValueError):
    """A Tensor message that does not describe a valid array."""


MAX_DIMENSIONS = 8  # the env service's tensors have 1 to 5


def proto_dtype(dtype) -> int:
    try:
        return _TO_PROTO[np.dtype(dtype)]
    except KeyError:
        raise TensorError(f"dtype {np.dtype(dtype)} has no proto DType") from None


def numpy_dtype(code: int) -> np.dtype:
    try:
        return _FROM_PROTO[code]
    except KeyError:
        raise TensorError(f"unknown tensor dtype code {code}") from None


def to_tensor(array) -> pb.Tensor:
    array = np.asarray(array)
    little = array.astype(array.dtype.newbyteorder("<"), copy=False)
    return pb.Tensor(
        dtype=proto_dtype(array.dtype),
        shape=list(array.shape),
        data=np.ascontiguousarray(little).tobytes(),
    )


def from_tensor(tensor: pb.Tensor) -> np.ndarray:
    """The array of ``tensor`` (a read-only view of its bytes)."""
    dtype = numpy_dtype(tensor.dtype)
    if len(tensor.shape) > MAX_DIMENSIONS:
        raise TensorError(
            f"tensor has {len(tensor.shape)} dimensions; at most {MAX_DIMENSIONS} are accepted"
        )
    shape = tuple(int(d) for d in tensor.shape)
    if any(d < 0 for d in shape):
        raise TensorError(f"tensor shape {shape} has a negative dimension")
    # In Python's integers: numpy's int64 product overflows for huge dimensions.
    expected = math.prod(shape) * dtype.itemsize
    if len(tensor.data) != expected:
        raise TensorError(
            f"tensor of shape {shape} and dtype {dtype.name} needs {expected} bytes, "
            f"got {len(tensor.data)}"
        )
    return np.frombuffer(tensor.data, dtype=dtype).reshape(shape)
