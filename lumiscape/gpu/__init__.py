"""OpenGL platform backends (EGL, OSMesa) and the shader loader."""
from lumiscape.gpu.context import GLContext, create_context, BACKENDS

__all__ = ["GLContext", "create_context", "BACKENDS"]
