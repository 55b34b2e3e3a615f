#version 430
// First level of triangle culling (ours, exact; occlusion.py, `OcclusionRenderer`): one
// invocation per unit, a run of at most 16 triangles of one draw range that lies inside one
// aligned block of 16 triangles of the index pool. The unit survives unless the block's
// bounding box (exact float32 minima and maxima of its vertices) shows that none of its
// triangles can produce a fragment that occlusion.frag keeps, by the tests of
// triangle_cull.comp applied to the box: wholly outside one of the planes through the eye that
// bound the tile's pixel centres, or before the near plane; or beyond the near plane with no
// pixel centre in the bounds of its projection, or at most MAX_CENTRES there, none of them in
// a direction that the fragment shader keeps. Survivors go to a list for triangle_cull.comp,
// whose dispatch size this pass counts up as it goes.
layout(local_size_x = 64) in;

const int MAX_CENTRES = 16;

struct Unit {
    uint first;    // index-pool position of the unit's first triangle
    uint tile;     // instance record of the tile
    uint command;  // draw command (in this call) that the kept triangles join
    uint count;    // triangles in the unit (1 to 16)
};

layout(std430, binding = 2) readonly buffer Records { vec4 records[]; }; // 3 per tile (occlusion.vert)
layout(std430, binding = 3) readonly buffer Units { Unit units[]; };
layout(std430, binding = 6) writeonly buffer Survivors { Unit survivors[]; };
layout(std430, binding = 7) buffer Dispatch { uint dispatch[]; };       // groups x, y, z; survivors; their triangles
layout(std430, binding = 8) readonly buffer Blocks { vec4 blocks[]; };   // lo, hi per block of 16 triangles

uniform uint n_units;
uniform mat3 projections[8];  // as in occlusion.vert
uniform vec2 tile_pixels[8];  // tile size in pixels, per volume slot
uniform float near;
uniform float pixel_margin;   // pixels
uniform bool horizon;
uniform vec3 window_origin[8];  // as in triangle_cull.comp
uniform vec3 window_dx[8];
uniform vec3 window_dy[8];
uniform float window_loose[8];  // as in triangle_cull.comp

const uint UNITS_PER_GROUP = 16u;  // triangle_cull.comp: 256 invocations = 16 units of 16

void main() {
    uint id = gl_GlobalInvocationID.x;
    if (id >= n_units) return;
    Unit u = units[id];
    uint block = u.first / 48u;  // 3 indices x 16 triangles
    vec4 eye = records[3u * u.tile];
    vec3 a = blocks[2u * block].xyz - eye.xyz, b = blocks[2u * block + 1u].xyz - eye.xyz;
    int s = int(eye.w + 0.5);
    mat3 P = projections[s];
    vec2 size = tile_pixels[s];
    vec2 reach = 1.0 - (1.0 - 2.0 * pixel_margin) / size;  // NDC of the outermost pixel centres
    vec2 lo_px = vec2(1e30), hi_px = vec2(-1e30);
    bool beyond = true, in_front = false;
    bvec4 inside = bvec4(false);  // per plane bounding the centres: is some corner inside it?
    for (int k = 0; k < 8; ++k) {
        vec3 q = vec3((k & 1) != 0 ? b.x : a.x, (k & 2) != 0 ? b.y : a.y, (k & 4) != 0 ? b.z : a.z);
        vec3 c = P * q;
        beyond = beyond && c.z > near;
        in_front = in_front || c.z > near;
        inside = bvec4(inside.x || c.x <= reach.x * c.z, inside.y || c.x >= -reach.x * c.z,
                       inside.z || c.y <= reach.y * c.z, inside.w || c.y >= -reach.y * c.z);
        vec2 p = c.xy / max(c.z, near);
        lo_px = min(lo_px, p);
        hi_px = max(hi_px, p);
    }
    bool keep = all(inside) && in_front;
    // with a corner at or before the near plane the projected bounds mean nothing: keep
    if (keep && beyond) {
        vec2 first = max(ceil((lo_px + 1.0) * 0.5 * size - pixel_margin - 0.5), vec2(0.0));
        vec2 last = min(floor((hi_px + 1.0) * 0.5 * size + pixel_margin - 0.5), size - 1.0);
        keep = all(lessThanEqual(first, last));
        vec2 span = last - first + 1.0;
        if (keep && span.x * span.y <= float(MAX_CENTRES)) {
            // drawable (horizon, receiver plane), as in triangle_cull.comp: linear in the centre
            vec3 n = records[3u * u.tile + 2u].xyz;
            bool plane = dot(n, n) > 0.0;
            vec2 lift_x = vec2(window_dx[s].z, dot(window_dx[s], n));
            vec2 lift_y = vec2(window_dy[s].z, dot(window_dy[s], n));
            vec2 lift_base = vec2(window_origin[s].z, dot(window_origin[s], n)) + window_loose[s];
            if (!horizon) { lift_base.x = 1.0; lift_x.x = 0.0; lift_y.x = 0.0; }
            if (!plane) { lift_base.y = 1.0; lift_x.y = 0.0; lift_y.y = 0.0; }
            keep = false;
            for (float y = first.y + 0.5; y <= last.y + 0.5 && !keep; y += 1.0) {
                vec2 lift_row = lift_base + y * lift_y;
                for (float x = first.x + 0.5; x <= last.x + 0.5; x += 1.0) {
                    keep = keep || all(greaterThan(lift_row + x * lift_x, vec2(0.0)));
                }
            }
        }
    }
    if (keep) {
        uint at = atomicAdd(dispatch[3], 1u);
        survivors[at] = u;
        atomicAdd(dispatch[4], u.count);
        if (at % UNITS_PER_GROUP == 0u) atomicAdd(dispatch[0], 1u);
    }
}
