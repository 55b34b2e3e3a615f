#version 430
// First level of triangle culling (ours, exact; occlusion.py, `OcclusionRenderer`): one
// invocation per unit, a run of at most TRIANGLE_CULL_BLOCK triangles of one draw range that
// lies inside one aligned block of TRIANGLE_CULL_BLOCK triangles of the index pool. The unit survives unless the block's
// bounding box (exact float32 minima and maxima of its vertices) shows that none of its
// triangles can produce a fragment that occlusion.frag keeps, by the tests of
// triangle_cull.comp applied to the box: wholly outside one of the planes through the eye that
// bound the tile's pixel centres, or before the near plane; or beyond the near plane with no
// pixel centre in the bounds of its projection, or at most MAX_CENTRES there, none of them in
// a direction that the fragment shader keeps. Survivors go to a list for triangle_cull.comp,
// whose dispatch size this pass counts up as it goes.
layout(local_size_x = BLOCK_CULL_GROUP) in;

#include "culling_common.glsl"

layout(std430, binding = BINDING_UNITS) readonly buffer Units { Unit units[]; };
layout(std430, binding = BINDING_SURVIVORS) writeonly buffer Survivors { Unit survivors[]; };
layout(std430, binding = BINDING_DISPATCH) buffer Dispatch { uint dispatch[]; };  // groups x, y, z; survivors; their triangles
layout(std430, binding = BINDING_BLOCKS) readonly buffer Blocks { vec4 blocks[]; };  // lo, hi per block of TRIANGLE_CULL_BLOCK triangles

uniform uint n_units;

void main() {
    uint id = gl_GlobalInvocationID.x;
    if (id >= n_units) return;
    Unit u = units[id];
    uint block = u.first / (3u * uint(TRIANGLE_CULL_BLOCK));  // 3 indices a triangle
    vec4 eye = records[uint(TILE_RECORD_VECS) * u.tile];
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
            vec3 n = records[uint(TILE_RECORD_VECS) * u.tile + 2u].xyz;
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
        if (at % uint(UNITS_PER_GROUP) == 0u) atomicAdd(dispatch[0], 1u);
    }
}
