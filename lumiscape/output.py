"""Image and table output (SPEC §1, §9): linear EXR through OpenImageIO with extra channels,
a display-referred sRGB PNG, and CSV. Every file is written to a temporary name in the
target folder and renamed, so a failed run never leaves a broken file behind and an
existing file is untouched until the new one is complete.

PNG exposure: the radiance of a white Lambertian surface under the unoccluded horizontal
global irradiance, ``E_gh / pi``, maps to display value 0.8 (times ``render.exposure``);
then each channel is clipped to [0, 1] and encoded with the sRGB transfer function
(IEC 61966-2-1). Channel values are broadband-split (r + g + b = broadband radiance), so a
neutral white has one third of the total in each channel.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import InputError

IMAGE_FORMATS = (".png", ".exr")


def check_output_path(path, formats=IMAGE_FORMATS) -> Path:
    """Fail early (before any work) on an unsupported format or an unwritable folder."""
    path = Path(path)
    if formats is not None and path.suffix.lower() not in formats:
        raise InputError(f"output {path}: unsupported format {path.suffix or '(none)'!r} (use {' or '.join(formats)})")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"output {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"output {path}: folder {folder} is not writable")
    if path.exists() and (path.is_dir() or not os.access(path, os.W_OK)):
        raise InputError(f"output {path}: exists and cannot be replaced")
    return path


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=str(path.parent or "."))
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def srgb_encode(linear):
    """sRGB transfer function (IEC 61966-2-1) of linear values in [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def display_image(radiance, white_radiance, exposure=1.0) -> np.ndarray:
    """8-bit sRGB (H, W, 3) from linear radiance (H, W, 3); see the module docstring."""
    scale = 0.8 * exposure / max(white_radiance / 3.0, 1e-12)
    return np.round(srgb_encode(radiance * scale) * 255.0).astype(np.uint8)


def write_image(path, pixels, channel_names, dtype):
    """Write (H, W, C) `pixels` with OpenImageIO, atomically."""
    import OpenImageIO as oiio

    path = Path(path)
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, dtype)
    spec.channelnames = tuple(channel_names)
    if path.suffix.lower() == ".exr":
        spec.attribute("compression", "zip")
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise InputError(f"output {path}: cannot create ({oiio.geterror()})")
        try:
            if not out.open(str(tmp), spec):
                raise InputError(f"output {path}: cannot open for writing ({out.geterror()})")
            if not out.write_image(np.ascontiguousarray(pixels)):
                raise InputError(f"output {path}: write failed ({out.geterror()})")
        finally:
            out.close()


def write_render(path, radiance, layers: dict, white_radiance, exposure=1.0):
    """Write a render: EXR (linear R, G, B + named float layers) or PNG (display sRGB)."""
    import OpenImageIO as oiio

    path = Path(path)
    if path.suffix.lower() == ".exr":
        names = ["R", "G", "B"] + list(layers)
        stack = np.concatenate([radiance] + [layers[k][..., None] for k in layers], axis=-1).astype(np.float32)
        write_image(path, stack, names, oiio.FLOAT)
    else:
        write_image(path, display_image(radiance, white_radiance, exposure), ["R", "G", "B"], oiio.UINT8)


def write_csv(path, header, columns, stream=None):
    """CSV with a header row; to `path` atomically, or to `stream` when path is None."""
    rows = np.column_stack(columns)
    lines = [",".join(header)] + [",".join(f"{v:.10g}" for v in row) for row in rows]
    text = "\n".join(lines) + "\n"
    if path is None:
        stream.write(text)
        return
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text)
