"""Image and table output : linear EXR through OpenImageIO with extra channels,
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
import contextvars
import os
import tempfile
from pathlib import Path

import numpy as np

from lumiscape.errors import InputError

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


class OutputError(InputError):
    """An output file could not be written (disk full, permissions, a failing writer). The
    command line reports it in one line naming the file and the system's reason, with exit
    status 3; nothing of the run's outputs has then replaced an existing file."""


_UNIT = contextvars.ContextVar("lumiscape_output_unit", default=None)


@contextlib.contextmanager
def output_unit():
    """Make every `atomic_path` inside the block one unit: each file is written to a temporary
    name as before, but the renames onto the real names wait until the block ends without an
    error, and then happen all together; on an error every temporary file is removed and no
    existing output has been touched. (A run's image, stats, CSV and maps stand or fall
    together.)"""
    pending = []
    token = _UNIT.set(pending)
    try:
        yield
        for tmp, path in pending:
            try:
                os.replace(tmp, path)
            except OSError as exc:
                raise OutputError(f"output {path}: cannot write ({exc.strerror or exc})") from None
    finally:
        _UNIT.reset(token)
        for tmp, _ in pending:
            if os.path.exists(tmp):
                os.unlink(tmp)


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds
    (at the end of the enclosing `output_unit`, if there is one). An OSError inside the block
    (a full disk) becomes an `OutputError` naming `path` and the system's reason."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=str(path.parent or "."))
    except OSError as exc:
        raise OutputError(f"output {path}: cannot write ({exc.strerror or exc})") from None
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    unit = _UNIT.get()
    handed_over = False
    try:
        try:
            yield Path(tmp)
            with open(tmp, "rb+") as f:  # a full disk may only show when the data reach it
                os.fsync(f.fileno())
        except OSError as exc:
            raise OutputError(f"output {path}: cannot write ({exc.strerror or exc})") from None
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        if unit is not None:
            unit.append((tmp, path))
            handed_over = True
        else:
            try:
                os.replace(tmp, path)
            except OSError as exc:
                raise OutputError(f"output {path}: cannot write ({exc.strerror or exc})") from None
    finally:
        if not handed_over and os.path.exists(tmp):
            os.unlink(tmp)


def srgb_encode(linear):
    """sRGB transfer function (IEC 61966-2-1) of linear values in [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def display_image(radiance, white_radiance, exposure=1.0) -> np.ndarray:
    """8-bit sRGB (rows, cols, 3) from linear radiance (rows, cols, 3); see the module docstring."""
    scale = 0.8 * exposure / max(white_radiance / 3.0, 1e-12)
    return np.round(srgb_encode(radiance * scale) * 255.0).astype(np.uint8)


def write_image(path, pixels, channel_names, dtype, attributes=None):
    """Write (rows, cols, C) `pixels` with OpenImageIO, atomically. attributes: header metadata, a
    str value each, or a (4, 4) numpy array for a matrix attribute (OIIO's TypeMatrix)."""
    import OpenImageIO as oiio

    path = Path(path)
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, dtype)
    spec.channelnames = tuple(channel_names)
    if path.suffix.lower() == ".exr":
        spec.attribute("compression", "zip")
    for name, value in (attributes or {}).items():
        if isinstance(value, np.ndarray):
            spec.attribute(name, oiio.TypeMatrix, tuple(float(v) for v in value.ravel()))
        else:
            spec.attribute(name, str(value))
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise OutputError(f"output {path}: cannot create ({_first_line(oiio.geterror())})")
        ok = False
        try:
            ok = bool(out.open(str(tmp), spec)) and bool(out.write_image(np.ascontiguousarray(pixels)))
        finally:
            ok = bool(out.close()) and ok
        # OpenImageIO's PNG writer reports a short write (a full disk) only through geterror(),
        # or, losing the file's tail at close, not at all: so the file is also read back.
        message = _first_line(out.geterror())
        if not ok or message or not _reads_back(tmp, pixels.shape):
            raise OutputError(f"output {path}: cannot write ({_write_failure_reason(tmp, message)})")


def _reads_back(path, shape) -> bool:
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    if image is None:
        oiio.geterror()
        return False
    try:
        data = image.read_image()
        return data is not None and tuple(data.shape) == tuple(shape) and not image.geterror()
    finally:
        image.close()


def _write_failure_reason(path, writer_message="") -> str:
    """The system's reason why `path` could not be written whole: one more byte written to it
    reports it (ENOSPC on a full disk); else the writer's own message."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND)
        try:
            os.write(fd, b"\0")
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as exc:
        return exc.strerror or str(exc)
    return writer_message or "the written file is incomplete"


def _first_line(message: str) -> str:
    lines = [line.strip() for line in str(message).splitlines() if line.strip()]
    return lines[0] if lines else ""


def image_attributes(provenance: dict | None, camera=None, when=None) -> dict:
    """Header attributes of a render: the `provenance` strings; ``DateTime`` the scene's own
    moment in its local time (EXIF's and OpenEXR's capDate format), so that the bytes do not
    depend on when the file was written (OpenImageIO would put the wall clock there); and,
    given the camera, OpenEXR's standard ``worldToCamera`` and ``worldToNDC`` matrices (Imath's
    row-vector convention: a point times the matrix; OpenImageIO's names ``worldtocamera`` and
    ``worldtoNDC``)."""
    attrs = dict(provenance or {})
    if when is not None:
        attrs["DateTime"] = when.strftime("%Y:%m:%d %H:%M:%S")
    if camera is not None:
        to_camera = camera.world_to_camera()
        attrs["worldtocamera"] = to_camera.T.astype(np.float32)
        attrs["worldtoNDC"] = (camera.camera_to_ndc() @ to_camera).T.astype(np.float32)
    return attrs


def write_render(path, radiance, layers: dict, white_radiance, exposure=1.0, attributes=None):
    """Write a render: EXR (linear R, G, B + named float layers) or PNG (display sRGB, with
    the string `attributes` as text chunks)."""
    import OpenImageIO as oiio

    path = Path(path)
    attributes = attributes or {}
    if path.suffix.lower() == ".exr":
        names = ["R", "G", "B"] + list(layers)
        stack = np.concatenate([radiance] + [layers[k][..., None] for k in layers], axis=-1).astype(np.float32)
        write_image(path, stack, names, oiio.FLOAT, attributes)
    else:
        text = {k: v for k, v in attributes.items() if not isinstance(v, np.ndarray)}
        write_image(path, display_image(radiance, white_radiance, exposure), ["R", "G", "B"], oiio.UINT8, text)


def write_csv_chunks(path, header, chunks, stream=None):
    """CSV with a header row from an iterable of column lists (one per chunk of rows), written
    as the chunks come: to `path` atomically (the real name appears only once every chunk is
    written), or to `stream` when path is None. Numbers with 10 significant digits."""
    def write(fh):
        fh.write(",".join(header) + "\n")
        for columns in chunks:
            np.savetxt(fh, np.column_stack(columns), fmt="%.10g", delimiter=",")

    if path is None:
        write(stream)
        return
    with atomic_path(path) as tmp:
        with open(tmp, "w") as fh:
            write(fh)


def write_csv(path, header, columns, stream=None):
    """CSV with a header row; to `path` atomically, or to `stream` when path is None."""
    write_csv_chunks(path, header, [columns], stream)
