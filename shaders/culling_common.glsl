// What block_cull.comp and triangle_cull.comp share (included by both): a culling unit and
// the per-tile uniforms of the drawability tests. Constants come from lumiscape.gpu.constants.
struct Unit {
    uint first;    // index-pool position of the unit's first triangle
    uint tile;     // instance record of the tile
    uint command;  // draw command (in this call) that the kept triangles join
    uint count;    // triangles in the unit (1 to TRIANGLE_CULL_BLOCK)
};

layout(std430, binding = BINDING_RECORDS) readonly buffer Records { vec4 records[]; };  // TILE_RECORD_VECS per tile (occlusion.vert)

uniform mat3 projections[VOLUME_SLOTS];  // as in occlusion.vert
uniform vec2 tile_pixels[VOLUME_SLOTS];  // tile size in pixels, per volume slot
uniform float near;
uniform float pixel_margin;   // pixels
uniform bool horizon;
// direction (world, from the eye; not unit) through tile pixel coordinates (x, y):
// window_origin + x * window_dx + y * window_dy, per volume slot
uniform vec3 window_origin[VOLUME_SLOTS];
uniform vec3 window_dx[VOLUME_SLOTS];
uniform vec3 window_dy[VOLUME_SLOTS];
// DRAWABLE_SLACK of the longest ray through a centre of the tile: the drawability tests' slack
uniform float window_loose[VOLUME_SLOTS];
