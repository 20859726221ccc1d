"""Conversions between ``sensor_msgs`` images / camera infos and numpy arrays (no cv_bridge).

Colour arrays are always in RGB channel order: :func:`image_to_array` turns ``bgr8`` into RGB
(and reports ``rgb8``), :func:`array_to_image` with ``bgr8`` takes RGB and writes BGR, so a round
trip gives back the same array for every encoding.

============  =====================  ===================================================
encoding      array                  meaning
============  =====================  ===================================================
``rgb8``      uint8 (H, W, 3)        colour
``bgr8``      uint8 (H, W, 3) (RGB)  colour, BGR in the message
``mono8``     uint8 (H, W)           grey
``32FC1``     float32 (H, W)         depth in metres
``16UC1``     uint16 (H, W)          depth in millimetres (``drdmp_core.depth_from_16uc1``)
============  =====================  ===================================================

Stamps are converted by :mod:`drdmp_ros._msgs` (``ns_to_stamp``, ``stamp_to_ns``, ...).
"""

from __future__ import annotations

import array

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import CameraInfo, Image

from drdmp_ros._msgs import ns_to_stamp

__all__ = [
    "ENCODINGS",
    "K_from_camera_info",
    "array_to_image",
    "camera_info_from_K",
    "image_to_array",
]

#: encoding -> (little-endian element dtype, channels)
ENCODINGS = {
    "rgb8": (np.dtype(np.uint8), 3),
    "bgr8": (np.dtype(np.uint8), 3),
    "mono8": (np.dtype(np.uint8), 1),
    "32FC1": (np.dtype("<f4"), 1),
    "16UC1": (np.dtype("<u2"), 1),
}


def _bytes_per_pixel(encoding: str) -> int:
    dtype, channels = ENCODINGS[encoding]
    return dtype.itemsize * channels


def image_to_array(msg: Image) -> tuple[np.ndarray, str]:
    """The pixels of a ``sensor_msgs/Image`` as a new numpy array.

    Parameters
    ----------
    msg : sensor_msgs.msg.Image
        Rows may be padded (``step`` > ``width`` * bytes per pixel); ``is_bigendian`` is honoured.

    Returns
    -------
    array : ndarray
        uint8 (H, W, 3) RGB for ``rgb8`` and ``bgr8``, uint8 (H, W) for ``mono8``, float32 (H, W)
        for ``32FC1``, uint16 (H, W) for ``16UC1``; native byte order, owning its memory.
    encoding : str
        ``msg.encoding``, except ``rgb8`` for ``bgr8`` (the array is RGB).

    Raises
    ------
    ValueError
        On an unsupported encoding, a zero width or height, ``step`` smaller than a row, or a data
        length other than ``height * step``.
    """
    enc = msg.encoding
    if enc not in ENCODINGS:
        raise ValueError(f"encoding: expected one of {sorted(ENCODINGS)}, got {enc!r}")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h == 0 or w == 0:
        raise ValueError(f"height, width: expected a non-empty image, got {w}x{h} ({enc})")
    row = w * _bytes_per_pixel(enc)
    if step < row:
        raise ValueError(f"step: expected >= width * {row // w} = {row} bytes ({enc}), got {step}")
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size != h * step:
        raise ValueError(
            f"data: expected height * step = {h} * {step} = {h * step} bytes, got {buf.size}"
        )
    dtype, channels = ENCODINGS[enc]
    if msg.is_bigendian and dtype.itemsize > 1:
        dtype = dtype.newbyteorder(">")
    pixels = buf.reshape(h, step)[:, :row].copy().view(dtype)
    pixels = pixels.reshape((h, w, channels) if channels > 1 else (h, w))
    if not dtype.isnative:
        pixels = pixels.astype(dtype.newbyteorder("="))
    if enc == "bgr8":
        return np.ascontiguousarray(pixels[..., ::-1]), "rgb8"
    return pixels, enc


def _stamp(stamp) -> Time:
    if stamp is None:
        return Time()
    if isinstance(stamp, Time):
        return stamp
    if isinstance(stamp, int | np.integer) and not isinstance(stamp, bool):
        return ns_to_stamp(int(stamp))
    raise ValueError(
        f"stamp: expected None, a builtin_interfaces/Time or int nanoseconds, got "
        f"{type(stamp).__name__}"
    )


def array_to_image(array_, encoding: str, stamp=None, frame_id: str = "") -> Image:
    """A ``sensor_msgs/Image`` holding ``array_`` (little-endian, unpadded rows).

    Parameters
    ----------
    array_ : ndarray
        uint8 (H, W, 3) RGB for ``rgb8`` and ``bgr8`` (written in BGR order for ``bgr8``),
        uint8 (H, W) for ``mono8``, float32 (H, W) for ``32FC1``, uint16 (H, W) for ``16UC1``.
    encoding : str
        One of :data:`ENCODINGS`.
    stamp : builtin_interfaces.msg.Time or int, optional
        Header stamp (int: nanoseconds); default zero.
    frame_id : str
        Header frame id.

    Raises
    ------
    ValueError
        On an unknown encoding, or an array whose dtype or shape does not fit it.
    """
    if encoding not in ENCODINGS:
        raise ValueError(f"encoding: expected one of {sorted(ENCODINGS)}, got {encoding!r}")
    dtype, channels = ENCODINGS[encoding]
    a = np.asarray(array_)
    want = "(H, W, 3)" if channels == 3 else "(H, W)"
    ok_shape = a.ndim == (3 if channels == 3 else 2) and (channels == 1 or a.shape[2] == 3)
    ok_dtype = a.dtype.kind == dtype.kind and a.dtype.itemsize == dtype.itemsize
    if not (ok_dtype and ok_shape and a.size):
        raise ValueError(
            f"array_: expected a non-empty {dtype.name} array of shape {want} for {encoding}, "
            f"got dtype {a.dtype} shape {tuple(a.shape)}"
        )
    if encoding == "bgr8":
        a = a[..., ::-1]
    a = np.ascontiguousarray(a, dtype=dtype)
    msg = Image()
    msg.header.stamp = _stamp(stamp)
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(a.shape[0]), int(a.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = msg.width * _bytes_per_pixel(encoding)
    data = array.array("B")
    data.frombytes(memoryview(a).cast("B"))
    msg.data = data
    return msg


def camera_info_from_K(K, width: int, height: int, frame_id: str = "", stamp=None) -> CameraInfo:
    """A ``sensor_msgs/CameraInfo`` of an ideal pinhole camera.

    Parameters
    ----------
    K : array_like, shape (3, 3)
        Camera matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``.
    width, height : int
        Image size (px).
    frame_id : str
        Optical frame.
    stamp : builtin_interfaces.msg.Time or int, optional
        Header stamp (int: nanoseconds); default zero.

    Returns
    -------
    info : CameraInfo
        ``plumb_bob`` with zero distortion, ``R = I``, ``P = [K | 0]``.
    """
    K = _checked_K(np.asarray(K, dtype=np.float64), "K")
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v <= 0:
            raise ValueError(f"{name}: expected a positive integer, got {v!r}")
    msg = CameraInfo()
    msg.header.stamp = _stamp(stamp)
    msg.header.frame_id = frame_id
    msg.width, msg.height = int(width), int(height)
    msg.distortion_model = "plumb_bob"
    msg.d = [0.0] * 5
    msg.k = K.ravel().tolist()
    msg.r = np.eye(3).ravel().tolist()
    msg.p = np.hstack([K, np.zeros((3, 1))]).ravel().tolist()
    return msg


def _checked_K(K: np.ndarray, name: str) -> np.ndarray:
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise ValueError(f"{name}: expected a finite (3, 3) matrix, got {K.tolist()}")
    if not (K[0, 0] > 0 and K[1, 1] > 0) or K[2, 2] != 1 or np.any(K[[1, 2, 2], [0, 0, 1]] != 0):
        raise ValueError(
            f"{name}: expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, "
            f"got {K.tolist()}"
        )
    return K


def K_from_camera_info(msg: CameraInfo) -> np.ndarray:
    """The camera matrix ``msg.k`` as a (3, 3) float64 array.

    Raises
    ------
    ValueError
        If ``k`` is not 9 finite numbers forming ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` with
        fx, fy > 0 (an uncalibrated camera sends zeros).
    """
    k = np.asarray(msg.k, dtype=np.float64)
    if k.size != 9:
        raise ValueError(f"camera_info.k: expected 9 numbers, got {k.size}")
    return _checked_K(k.reshape(3, 3), "camera_info.k")
