#version 430
// First level of triangle culling (ours, exact; occlusion.py, `OcclusionRenderer`): one
// invocation per unit, a run of at most 16 triangles of one draw range that lies inside one
// aligned block of 16 triangles of the index pool. The unit survives unless the block's
// bounding box (exact float32 minima and maxima of its vertices) shows that none of its
// triangles can produce a fragment: the tests of triangle_cull.comp, applied to the box (below
// the horizon, behind the receiver's plane, wholly outside one of the planes through the eye that
// bound the tile's pixel centres or before the near plane, or beyond the near plane with
// projected bounds that hold no pixel centre of the tile). Survivors go to a list for triangle_cull.comp, whose
// dispatch size this pass counts up as it goes.
layout(local_size_x = 64) in;

struct Unit {
    uint first;    // index-pool position of the unit's first triangle
    uint tile;     // instance record of the tile
    uint command;  // draw command (in this call) that the kept triangles join
    uint count;    // triangles in the unit (1 to 16)
};

layout(std430, binding = 8) readonly buffer Blocks { vec4 blocks[]; };   // lo, hi per block of 16 triangles
layout(std430, binding = 2) readonly buffer Records { vec4 records[]; }; // 3 per tile (occlusion.vert)
layout(std430, binding = 3) readonly buffer Units { Unit units[]; };
layout(std430, binding = 6) writeonly buffer Survivors { Unit survivors[]; };
layout(std430, binding = 7) buffer Dispatch { uint dispatch[]; };       // groups x, y, z; survivors

uniform uint n_units;
uniform mat3 projections[8];  // as in occlusion.vert
uniform vec2 tile_pixels[8];  // tile size in pixels, per volume slot
uniform float near;
uniform float plane_margin;   // metres
uniform float pixel_margin;   // pixels
uniform bool horizon;

const uint UNITS_PER_GROUP = 16u;  // triangle_cull.comp: 256 invocations = 16 units of 16

void main() {
    uint id = gl_GlobalInvocationID.x;
    if (id >= n_units) return;
    Unit u = units[id];
    uint block = u.first / 48u;  // 3 indices x 16 triangles
    vec3 lo = blocks[2u * block].xyz, hi = blocks[2u * block + 1u].xyz;
    vec4 eye = records[3u * u.tile];
    int s = int(eye.w + 0.5);
    vec3 a = lo - eye.xyz, b = hi - eye.xyz;

    bool keep = !(horizon && b.z < -plane_margin);
    if (keep) {
        vec3 n = records[3u * u.tile + 2u].xyz;
        // the box's largest height over the receiver's plane
        vec3 far_corner = mix(a, b, step(0.0, n));
        keep = !(dot(n, n) > 0.0 && dot(far_corner, n) < -plane_margin);
    }
    if (keep) {
        mat3 P = projections[s];
        vec2 size = tile_pixels[s];
        vec2 reach = 1.0 - (1.0 - 2.0 * pixel_margin) / size;  // NDC of the outermost pixel centres
        vec2 lo_px = vec2(1e30), hi_px = vec2(-1e30);
        bool beyond = true;
        // per plane through the eye bounding the tile's centres: is some corner inside it?
        bvec4 inside = bvec4(false);
        bool in_front = false;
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
        keep = all(inside) && in_front;
        // with a corner at or before the near plane the projected bounds mean nothing: keep
        if (keep && beyond) {
            vec2 first = max(ceil((lo_px + 1.0) * 0.5 * size - pixel_margin - 0.5), vec2(0.0));
            vec2 last = min(floor((hi_px + 1.0) * 0.5 * size + pixel_margin - 0.5), size - 1.0);
            keep = all(lessThanEqual(first, last));
        }
    }
    if (keep) {
        uint at = atomicAdd(dispatch[3], 1u);
        survivors[at] = u;
        if (at % UNITS_PER_GROUP == 0u) atomicAdd(dispatch[0], 1u);
    }
}
