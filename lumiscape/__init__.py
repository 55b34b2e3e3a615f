"""lumiscape: headless OpenGL rendering of outdoor scenes under a physical sun and clear sky.

Implements Nakamae, Tadamura, Jiao, Kato & Miyoshi (1998), "High-speed landscape rendering
with skylight illuminance and solar penumbra effects", IPSJ Journal (1998).

Modules, in the order data flows through them:
scene (files, geometry) -> sun, atmosphere, skymodels, seasonal, lighting (sun and sky) ->
parallelepiped (receiving box, coefficients) -> culling (candidates, the proposed method) ->
occlusion (GL passes) -> illuminance (eq. 1, sun fraction) -> shading -> output.
`pipeline` strings them together; `cli` is the command line.
"""
__version__ = "0.1.0"
