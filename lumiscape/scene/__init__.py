"""Stage 1, the scene: scene files and their checks, model files (parts, materials, textures), the
procedural landscape, the camera. Frame: world metres, x east, y north, z up."""
