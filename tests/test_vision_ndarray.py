"""The numpy <-> cv::Mat header (host_cpp/python/ndarray.hpp), through the module's test hooks."""

from __future__ import annotations

import gc

import numpy as np
import pytest
from ards import _host


def test_contiguous_image_is_viewed_not_copied():
    a = np.arange(540 * 960 * 3, dtype=np.uint8).reshape(540, 960, 3)
    info = _host._view_info(a)
    assert not info["copied"]
    assert info["data"] == a.ctypes.data
    assert (info["rows"], info["cols"], info["channels"]) == (540, 960, 3)
    assert info["sum"] == pytest.approx(float(a[..., 0].sum()))  # cv::sum()[0]: channel 0


def test_crop_of_a_larger_array_is_viewed_with_its_row_stride():
    big = np.random.default_rng(0).integers(0, 255, (600, 1000, 3), dtype=np.uint8)
    crop = big[10:550, 20:980]
    info = _host._view_info(crop)
    assert not info["copied"]
    assert info["data"] == crop.ctypes.data
    assert info["step"] == big.strides[0]
    assert info["sum"] == pytest.approx(float(crop[..., 0].astype(np.int64).sum()))


def test_layouts_a_mat_cannot_view_are_copied_with_the_same_values():
    a = np.random.default_rng(1).integers(0, 255, (50, 80, 3), dtype=np.uint8)
    for odd in (a[:, ::2], a[::-1], np.asfortranarray(a), a.transpose(1, 0, 2)):
        info = _host._view_info(odd)
        assert info["copied"]
        assert info["sum"] == pytest.approx(float(odd[..., 0].astype(np.int64).sum()))


def test_float_maps_and_grey_images():
    f = np.linspace(0, 1, 200, dtype=np.float32).reshape(10, 20)
    info = _host._float_view_info(f)
    assert not info["copied"] and info["data"] == f.ctypes.data
    assert info["sum"] == pytest.approx(float(f.sum()), rel=1e-6)
    grey = np.ones((4, 5), np.uint8)
    assert _host._view_info(grey)["channels"] == 1


@pytest.mark.parametrize(
    ("arr", "exc", "match"),
    [
        (np.zeros((4, 5, 3), np.float32), TypeError, "expected dtype uint8, got float32"),
        (np.zeros((4, 5, 3), np.int16), TypeError, "got int16"),
        (np.zeros((4, 5, 2), np.uint8), ValueError, "shape HxW or HxWx3 or HxWx4, got 4x5x2"),
        (np.zeros(5, np.uint8), ValueError, "got 5"),
        (np.zeros((0, 5), np.uint8), ValueError, "empty"),
        ([[1, 2], [3, 4]], TypeError, "expected a numpy array"),
    ],
)
def test_wrong_dtype_or_shape_is_refused_naming_the_argument(arr, exc, match):
    with pytest.raises(exc, match=match):
        _host._view_info(arr)
    with pytest.raises(exc, match=r"^array: "):
        _host._view_info(arr)


@pytest.mark.parametrize(
    ("channels", "dtype"), [(1, "uint8"), (3, "uint8"), (1, "float32"), (2, "int32")]
)
def test_mat_to_numpy_keeps_layout_values_and_ownership(channels, dtype):
    out = _host._make_mat(7, 11, channels, dtype)
    expected_shape = (7, 11) if channels == 1 else (7, 11, channels)
    assert out.shape == expected_shape and out.dtype == np.dtype(dtype)
    flat = np.arange(out.size) % 251
    np.testing.assert_array_equal(out.reshape(-1), flat.astype(out.dtype))
    # The array owns the Mat's buffer through a capsule: it outlives every C++ object.
    view = out[2:5]
    del out
    gc.collect()
    assert int(view[0].reshape(-1)[0]) == (2 * 11 * channels) % 251
    assert view.base is not None


def test_mat_to_numpy_is_writable_and_not_shared():
    a = _host._make_mat(3, 3, 1, "uint8")
    b = _host._make_mat(3, 3, 1, "uint8")
    a[0, 0] = 200
    assert b[0, 0] == 0
