"""The one place an OpenGL context is made (``--gl egl|osmesa``, ``LUMISCAPE_GL``).

- ``egl``: moderngl's standalone context through glcontext's EGL backend (Mesa's llvmpipe on a
  machine without a GPU, the NVIDIA driver on one with it).
- ``osmesa``: Mesa's off-screen renderer through ctypes: ``OSMesaCreateContextAttribs`` asks for
  a 4.5 core profile, ``OSMesaMakeCurrent`` binds a tiny buffer (we render into framebuffer
  objects only), and ``OSMesaGetProcAddress`` is moderngl's function loader.

Both need OpenGL 4.3 core or newer (multi-draw indirect, gl_ClipDistance, integer targets).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
from dataclasses import dataclass

from lumiscape.errors import GLUnavailableError, InputError

BACKENDS = ("egl", "osmesa")
REQUIRED_GL = 430
GL_CLIP_DISTANCE0 = 0x3000
GL_RENDERBUFFER, GL_DEPTH_COMPONENT32F, GL_RENDERBUFFER_INTERNAL_FORMAT = 0x8D41, 0x8CAC, 0x8D44
GL_LOWER_LEFT, GL_NEGATIVE_ONE_TO_ONE, GL_ZERO_TO_ONE = 0x8CA1, 0x935E, 0x935F
GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE0, GL_SAMPLER_BINDING = 0x2802, 0x2803, 0x84C0, 0x8919
GL_WRAP_MODES = {"repeat": 0x2901, "clamp": 0x812F, "mirror": 0x8370}  # REPEAT, CLAMP_TO_EDGE, MIRRORED_REPEAT
GL_SUBPIXEL_BITS = 0x0D50

_INSTALL_HINT = {
    "egl": "install Mesa's EGL: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri",
    "osmesa": "install Mesa's OSMesa: apt-get install libosmesa6 libgl1-mesa-dri",
}


class _OSMesaLoader:
    """moderngl function loader over an OSMesa context (the protocol moderngl expects)."""

    OSMESA_FORMAT, OSMESA_RGBA = 0x22, 0x1908
    OSMESA_PROFILE, OSMESA_CORE_PROFILE = 0x33, 0x34
    OSMESA_MAJOR, OSMESA_MINOR = 0x36, 0x37

    def __init__(self):
        name = ctypes.util.find_library("OSMesa") or "libOSMesa.so.8"
        try:
            lib = ctypes.CDLL(name)
        except OSError:
            try:
                lib = ctypes.CDLL("libOSMesa.so.6")
            except OSError:
                raise GLUnavailableError(f"gl backend 'osmesa': libOSMesa not found; {_INSTALL_HINT['osmesa']}") from None
        lib.OSMesaCreateContextAttribs.restype = ctypes.c_void_p
        lib.OSMesaCreateContextAttribs.argtypes = [ctypes.POINTER(ctypes.c_int), ctypes.c_void_p]
        lib.OSMesaMakeCurrent.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_int]
        lib.OSMesaGetProcAddress.restype = ctypes.c_void_p
        lib.OSMesaGetProcAddress.argtypes = [ctypes.c_char_p]
        lib.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
        for major, minor in ((4, 6), (4, 5), (4, 3)):
            attrs = (ctypes.c_int * 11)(self.OSMESA_FORMAT, self.OSMESA_RGBA, self.OSMESA_PROFILE,
                                        self.OSMESA_CORE_PROFILE, self.OSMESA_MAJOR, major,
                                        self.OSMESA_MINOR, minor, 0, 0, 0)
            handle = lib.OSMesaCreateContextAttribs(attrs, None)
            if handle:
                break
        else:
            raise GLUnavailableError(f"gl backend 'osmesa': could not create a GL 4.3+ core context; {_INSTALL_HINT['osmesa']}")
        self._buffer = (ctypes.c_ubyte * 64)()
        if not lib.OSMesaMakeCurrent(handle, self._buffer, 0x1401, 4, 4):
            raise GLUnavailableError("gl backend 'osmesa': OSMesaMakeCurrent failed")
        self._lib, self._handle = lib, handle

    def load_opengl_function(self, name):
        return self._lib.OSMesaGetProcAddress(name.encode()) or 0

    def make_current(self):
        if self._handle and not self._lib.OSMesaMakeCurrent(self._handle, self._buffer, 0x1401, 4, 4):
            raise GLUnavailableError("gl backend 'osmesa': OSMesaMakeCurrent failed")

    def release(self):
        if self._handle:
            self._lib.OSMesaDestroyContext(self._handle)
            self._handle = None

    def __enter__(self):
        self.make_current()
        return self

    def __exit__(self, *args):
        return None


class DeviceCalls:
    """The few GL calls that wait for the device (compute dispatches, indirect draws, barriers),
    made through ctypes: ctypes lets go of Python's GIL for the length of a call, which moderngl
    does not, so a worker thread (the next batch's candidate lists, `occlusion`) runs while the
    device works. The objects are moderngl's (their ``glo`` names); moderngl binds what it needs
    before each of its own calls, so nothing here has to be restored."""

    GL_DISPATCH_INDIRECT_BUFFER, GL_DRAW_INDIRECT_BUFFER = 0x90EE, 0x8F3F
    GL_TRIANGLES, GL_UNSIGNED_INT = 0x0004, 0x1405
    GL_ALL_BARRIER_BITS = 0xFFFFFFFF

    def __init__(self, proc, backend):
        u, i, p = ctypes.c_uint, ctypes.c_int, ctypes.c_void_p

        def load(name, *argtypes):
            address = proc(name.encode())
            if not address:
                raise GLUnavailableError(f"gl backend {backend!r}: {name} not found")
            return ctypes.CFUNCTYPE(None, *argtypes)(address)

        self._use_program = load("glUseProgram", u)
        self._bind_buffer = load("glBindBuffer", u, u)
        self._bind_vertex_array = load("glBindVertexArray", u)
        self._dispatch = load("glDispatchCompute", u, u, u)
        self._dispatch_indirect = load("glDispatchComputeIndirect", ctypes.c_ssize_t)
        self._multi_draw = load("glMultiDrawElementsIndirect", u, u, p, i, i)
        self._barrier = load("glMemoryBarrier", u)
        self._finish = load("glFinish")

    def dispatch(self, program, groups_x):
        """glDispatchCompute(groups_x, 1, 1) of a moderngl ComputeShader."""
        self._use_program(program.glo)
        self._dispatch(int(groups_x), 1, 1)

    def dispatch_indirect(self, program, buffer):
        """glDispatchComputeIndirect with the group counts at the start of `buffer`."""
        self._use_program(program.glo)
        self._bind_buffer(self.GL_DISPATCH_INDIRECT_BUFFER, buffer.glo)
        self._dispatch_indirect(0)
        self._bind_buffer(self.GL_DISPATCH_INDIRECT_BUFFER, 0)

    def draw_indirect(self, vertex_array, buffer, count, first=0):
        """glMultiDrawElementsIndirect of `count` triangle commands (5 uints each) from
        command `first` of `buffer`, with a moderngl VertexArray (uint32 indices) and its program."""
        self._use_program(vertex_array.program.glo)
        self._bind_vertex_array(vertex_array.glo)
        self._bind_buffer(self.GL_DRAW_INDIRECT_BUFFER, buffer.glo)
        self._multi_draw(self.GL_TRIANGLES, self.GL_UNSIGNED_INT, ctypes.c_void_p(20 * int(first)), int(count), 20)
        self._bind_buffer(self.GL_DRAW_INDIRECT_BUFFER, 0)
        self._bind_vertex_array(0)

    def barrier(self):
        """glMemoryBarrier(GL_ALL_BARRIER_BITS)."""
        self._barrier(self.GL_ALL_BARRIER_BITS)

    def finish(self):
        """glFinish: wait for the device here (without the GIL) rather than in a later read."""
        self._finish()


@dataclass
class GLContext:
    """A moderngl context with what lumiscape needs to know about it; `device` makes the calls
    that wait for the GL device without holding Python's GIL (`DeviceCalls`)."""

    backend: str
    ctx: object
    _proc: object

    def __post_init__(self):
        self.device = DeviceCalls(self._proc, self.backend)

    def make_current(self):
        """Make this context current on the calling thread: another context (a second backend,
        a CLI call inside the same process) may have been made current since."""
        self.ctx.__enter__()

    def enable_clip_distances(self, count: int):
        """glEnable(GL_CLIP_DISTANCEi) for i < count (moderngl has no flag for these)."""
        gl_enable = self._function("glEnable", ctypes.c_uint)
        for i in range(count):
            gl_enable(GL_CLIP_DISTANCE0 + i)

    def _function(self, name, *argtypes):
        address = self._proc(name.encode())
        if not address:
            raise GLUnavailableError(f"gl backend {self.backend!r}: {name} not found")
        return ctypes.CFUNCTYPE(None, *argtypes)(address)

    def clip_depth_zero_to_one(self, enabled: bool):
        """glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE or GL_NEGATIVE_ONE_TO_ONE) (core in GL 4.5).
        Clip-space depth in [0, w] is what a reversed, infinite float depth range needs
        (`visible`); every other pass runs with GL's default [-w, w]."""
        self._function("glClipControl", ctypes.c_uint, ctypes.c_uint)(
            GL_LOWER_LEFT, GL_ZERO_TO_ONE if enabled else GL_NEGATIVE_ONE_TO_ONE)

    def float_depth_renderbuffer(self, size):
        """A moderngl depth renderbuffer whose storage is 32-bit float (GL_DEPTH_COMPONENT32F):
        moderngl makes 24-bit fixed-point depth only, so its storage is specified again here
        (a renderbuffer's storage may be, unlike a texture's immutable one), and checked."""
        rb = self.ctx.depth_renderbuffer(size)
        bind = self._function("glBindRenderbuffer", ctypes.c_uint, ctypes.c_uint)
        bind(GL_RENDERBUFFER, rb.glo)
        self._function("glRenderbufferStorage", ctypes.c_uint, ctypes.c_uint, ctypes.c_int, ctypes.c_int)(
            GL_RENDERBUFFER, GL_DEPTH_COMPONENT32F, int(size[0]), int(size[1]))
        value = ctypes.c_int(0)
        self._function("glGetRenderbufferParameteriv", ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_int))(
            GL_RENDERBUFFER, GL_RENDERBUFFER_INTERNAL_FORMAT, ctypes.byref(value))
        bind(GL_RENDERBUFFER, 0)
        if value.value != GL_DEPTH_COMPONENT32F:
            rb.release()
            raise GLUnavailableError(f"gl backend {self.backend!r}: no 32-bit float depth buffer "
                                     f"(got internal format {value.value:#x})")
        return rb

    def bind_wrap_sampler(self, texture, unit: int, wrap_s: str, wrap_t: str):
        """Bind `texture` to texture unit `unit` with a new trilinear sampler whose wrap modes
        are "repeat", "clamp" (to edge) or "mirror" (mirrored repeat) per axis, which GL then
        applies at every mipmap level. moderngl's samplers know repeat and clamp only and do not
        expose their GL name: the name is read back from the unit, and the modes set on it."""
        sampler = self.ctx.sampler(texture=texture, filter=(self.ctx.LINEAR_MIPMAP_LINEAR, self.ctx.LINEAR))
        sampler.use(unit)
        self._function("glActiveTexture", ctypes.c_uint)(GL_TEXTURE0 + unit)
        name = ctypes.c_int(0)
        self._function("glGetIntegerv", ctypes.c_uint, ctypes.POINTER(ctypes.c_int))(GL_SAMPLER_BINDING, ctypes.byref(name))
        parameter = self._function("glSamplerParameteri", ctypes.c_uint, ctypes.c_uint, ctypes.c_int)
        for pname, mode in ((GL_TEXTURE_WRAP_S, wrap_s), (GL_TEXTURE_WRAP_T, wrap_t)):
            parameter(name.value, pname, GL_WRAP_MODES[mode])
        self._function("glActiveTexture", ctypes.c_uint)(GL_TEXTURE0)
        return sampler

    def subpixel_bits(self) -> int:
        """GL_SUBPIXEL_BITS: the rasteriser snaps vertex positions to 2^-bits of a pixel."""
        value = ctypes.c_int(0)
        self._function("glGetIntegerv", ctypes.c_uint, ctypes.POINTER(ctypes.c_int))(GL_SUBPIXEL_BITS, ctypes.byref(value))
        return int(value.value)

    def info(self) -> dict:
        c = self.ctx
        return {
            "backend": self.backend,
            "renderer": c.info["GL_RENDERER"],
            "vendor": c.info["GL_VENDOR"],
            "version": c.info["GL_VERSION"],
            "version_code": c.version_code,
            "max_texture_size": c.info["GL_MAX_TEXTURE_SIZE"],
            "max_viewport_dims": list(c.info["GL_MAX_VIEWPORT_DIMS"]),
            "max_clip_distances": c.info.get("GL_MAX_CLIP_DISTANCES"),
            "subpixel_bits": self.subpixel_bits(),
            "multi_draw_indirect": "GL_ARB_multi_draw_indirect" in c.extensions or c.version_code >= 430,
        }

    def draws_on_the_cpu(self) -> bool:
        """Whether the GL is a software rasteriser (Mesa's llvmpipe or softpipe)."""
        renderer = str(self.ctx.info.get("GL_RENDERER", "")).lower()
        return any(name in renderer for name in ("llvmpipe", "softpipe", "swrast"))

    def second(self) -> "SecondContext":
        """A second context of this backend on a thread of its own (`SecondContext`), made on
        first use and kept until `release`."""
        if self.__dict__.get("_second") is None:
            self.__dict__["_second"] = SecondContext(self.backend)
        return self.__dict__["_second"]

    def release(self):
        second = self.__dict__.pop("_second", None)
        if second is not None:
            second.release()
        try:
            self.ctx.release()
        except Exception:  # release is best-effort at shutdown
            pass


class SecondContext:
    """Another context of the same backend, current on one worker thread that runs whatever is
    submitted to it: a software rasteriser (llvmpipe) does a draw's vertex work on the thread
    that draws, on one core, so two contexts drawing different batches keep two cores busy."""

    def __init__(self, backend):
        from concurrent.futures import ThreadPoolExecutor

        self._thread = ThreadPoolExecutor(1, thread_name_prefix="lumiscape-gl2")
        self.gl = self._thread.submit(create_context, backend).result()

    def submit(self, fn, *args):
        """Run fn(*args) on the context's thread; a Future of its result."""
        return self._thread.submit(fn, *args)

    def release(self):
        try:
            self._thread.submit(self.gl.release).result()
        finally:
            self._thread.shutdown(wait=True)


def _egl_proc():
    name = ctypes.util.find_library("EGL") or "libEGL.so.1"
    lib = ctypes.CDLL(name)
    lib.eglGetProcAddress.restype = ctypes.c_void_p
    lib.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    return lib.eglGetProcAddress


def resolve_backend(name: str | None) -> str:
    """The backend to use: `name`, else $LUMISCAPE_GL, else 'egl'."""
    chosen = name or os.environ.get("LUMISCAPE_GL") or "egl"
    chosen = chosen.strip().lower()
    if chosen not in BACKENDS:
        raise InputError(f"gl backend {chosen!r}: expected one of {', '.join(BACKENDS)} (--gl or LUMISCAPE_GL)")
    return chosen


def create_context(backend: str | None = None) -> GLContext:
    """Create a standalone OpenGL 4.3+ core context on `backend` ('egl' or 'osmesa')."""
    import moderngl

    name = resolve_backend(backend)
    try:
        if name == "egl":
            try:
                proc = _egl_proc()
            except OSError:
                raise GLUnavailableError(f"gl backend 'egl': libEGL not found; {_INSTALL_HINT['egl']}") from None
            ctx = moderngl.create_context(standalone=True, backend="egl", require=REQUIRED_GL)
        else:
            loader = _OSMesaLoader()
            ctx = moderngl.create_context(standalone=True, require=REQUIRED_GL, context=loader)
            lib = loader._lib
            proc = lib.OSMesaGetProcAddress
    except GLUnavailableError:
        raise
    except ValueError as exc:  # moderngl: "Requested OpenGL version 430, got version ..."
        raise GLUnavailableError(f"gl backend {name!r}: {exc}; OpenGL 4.3 core is needed ({_INSTALL_HINT[name]})") from None
    except Exception as exc:
        raise GLUnavailableError(f"gl backend {name!r} cannot start ({type(exc).__name__}: {exc}); {_INSTALL_HINT[name]}") from None
    return GLContext(name, ctx, proc)
