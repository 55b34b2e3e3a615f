"""Stage 6, rendering: visible surfaces, calculation points and their lighting, interpolation,
effects a scene calls for, shading and the render entry; receivers."""
