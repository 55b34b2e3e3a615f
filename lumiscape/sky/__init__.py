"""Stage 2, sun and sky: the sun's position, the single-scattering atmosphere and the standard sky
models, and the seasonal correction of the sun/sky energy ratio (paper §5)."""
