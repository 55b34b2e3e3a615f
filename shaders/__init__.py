"""The GLSL sources of lumiscape, installed as the package ``lumiscape.shaders`` and read by
name with importlib.resources (`lumiscape.gpu.shaders`)."""
