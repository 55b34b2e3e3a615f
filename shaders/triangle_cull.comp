#version 430
// Triangle culling before an occlusion draw (ours, not the paper's; exact: occlusion.py,
// `OcclusionRenderer`). For each (command, triangle) pair of one call, the triangle is kept,
// i.e. appended to its tile's slice of the output index list, unless it provably cannot
// produce a fragment that occlusion.frag keeps. Every test asks what the rasteriser and the
// fragment shader would do, never where the triangle lies: a fragment exists only at a pixel
// centre that the triangle covers inside the tile and beyond the near plane, and the fragment
// shader keeps it only if the direction through that centre is above the horizon (skylight
// passes) and in front of the receiver's plane (its interpolated position lies on that ray).
// Dropped:
//  - a triangle wholly outside one of the planes through the eye that bound the tile's pixel
//    centres (widened by `pixel_margin` pixels), or wholly before the near plane;
//  - one beyond the near plane whose projection has no pixel centre of the tile within
//    `pixel_margin` pixels: none in its bounds, or at most MAX_CENTRES there and each of them
//    outside one of its edges by more than the margin, or in a direction that the fragment
//    shader discards (its thresholds loosened by DRAWABLE_SLACK of the tile's longest centre ray).
// A small triangle whose every centre in its bounds is surely covered or surely not is
// neither kept nor dropped: its coverage is stored here, into its own channel's target (real
// polygons, or the small-node boxes).
// The projection is the vertex shader's, in float32; the margin covers its rounding and the
// rasteriser's sub-pixel snapping. Coverage is a union, so the order of the kept triangles
// (atomic, arbitrary) does not matter.
// Second level: the units that block_cull.comp kept, UNITS_PER_GROUP to a work group, one invocation per
// triangle (the unit table comes from the CPU, so no invocation searches for its command).
layout(local_size_x = TRIANGLE_CULL_GROUP) in;  // UNITS_PER_GROUP units of TRIANGLE_CULL_BLOCK

#include "culling_common.glsl"

// the vertex record (xyz scene frame, w proxy) of every index-pool entry: positions[pool[k]]
layout(std430, binding = BINDING_CORNERS) readonly buffer Corners { vec4 corners[]; };
layout(std430, binding = BINDING_POOL) readonly buffer Pool { uint pool[]; };            // index pool
layout(std430, binding = BINDING_INDIRECT) buffer Indirect { uint indirect[]; };         // COMMAND_WORDS per command: count, 1, first, 0, tile
layout(std430, binding = BINDING_KEPT) writeonly buffer Kept { uint kept[]; };           // output index list
layout(std430, binding = BINDING_SURVIVORS) readonly buffer Survivors { Unit survivors[]; };  // from block_cull.comp
layout(std430, binding = BINDING_DISPATCH) readonly buffer Dispatch { uint dispatch[]; };    // [3]: survivors

// Writing coverage (ours, exact): with `write_coverage`, a small triangle whose every centre
// is surely covered or surely not (see below) has its coverage stored here, not drawn.
uniform bool write_coverage;
uniform float write_margin;    // pixels: "surely" for the edges
uniform float window_sure[VOLUME_SLOTS];  // "surely" for drawability (a larger multiple of the longest ray)
uniform vec2 target_size;      // pixels of the coverage target (the records' NDC are its)
layout(r8, binding = COVERAGE_IMAGE_UNIT) writeonly uniform image2D coverage;  // the real polygons' channel
layout(r8, binding = BOX_COVERAGE_IMAGE_UNIT) writeonly uniform image2D box_coverage;  // the small-node boxes' channel
layout(std430, binding = BINDING_WRITTEN) buffer Written { uint written[]; };  // [0]: triangles written

void main() {
    uint unit = gl_WorkGroupID.x * uint(UNITS_PER_GROUP) + gl_LocalInvocationID.x / uint(TRIANGLE_CULL_BLOCK);
    if (unit >= dispatch[3]) return;
    Unit c = survivors[unit];
    uint t = gl_LocalInvocationID.x % uint(TRIANGLE_CULL_BLOCK);
    if (t >= c.count) return;
    uint base = c.first + 3u * t;
    vec4 eye = records[uint(TILE_RECORD_VECS) * c.tile];
    int s = int(eye.w + 0.5);
    mat3 P = projections[s];
    vec4 v0 = corners[base], v1 = corners[base + 1u], v2 = corners[base + 2u];
    vec3 c0 = P * (v0.xyz - eye.xyz);
    vec3 c1 = P * (v1.xyz - eye.xyz);
    vec3 c2 = P * (v2.xyz - eye.xyz);

    // outside one of the planes through the eye that bound the tile's pixel centres (widened
    // by the margin), or before the near plane: no centre can be covered, whatever the depths
    vec2 size = tile_pixels[s];
    vec2 reach = 1.0 - (1.0 - 2.0 * pixel_margin) / size;  // NDC of the outermost centres
    vec3 right = vec3(c0.x, c1.x, c2.x), up = vec3(c0.y, c1.y, c2.y), depth = vec3(c0.z, c1.z, c2.z);
    bool keep = !(all(greaterThan(right, reach.x * depth)) || all(lessThan(right, -reach.x * depth))
                  || all(greaterThan(up, reach.y * depth)) || all(lessThan(up, -reach.y * depth))
                  || all(lessThanEqual(depth, vec3(near))));
    // a vertex at or before the near plane: the clipper makes new vertices; keep
    if (keep && min(c0.z, min(c1.z, c2.z)) > near) {
        vec2 p0 = (c0.xy / c0.z + 1.0) * 0.5 * size;
        vec2 p1 = (c1.xy / c1.z + 1.0) * 0.5 * size;
        vec2 p2 = (c2.xy / c2.z + 1.0) * 0.5 * size;
        // pixel centres k + 0.5 inside [min - m, max + m]: k from ceil(min - m - 0.5) to
        // floor(max + m - 0.5), within the tile
        vec2 first = max(ceil(min(p0, min(p1, p2)) - pixel_margin - 0.5), vec2(0.0));
        vec2 last = min(floor(max(p0, max(p1, p2)) + pixel_margin - 0.5), size - 1.0);
        keep = all(lessThanEqual(first, last));
        vec2 span = last - first + 1.0;
        float area = (p1.x - p0.x) * (p2.y - p0.y) - (p1.y - p0.y) * (p2.x - p0.x);
        // few centres in the bounds (the usual small triangle): is one of them within the
        // margin of the triangle (edge functions, oriented by the area's sign), and drawable?
        if (keep && span.x * span.y <= float(MAX_CENTRES) && abs(area) > 1e-6) {
            // every test is linear in the centre q: value(q) = base + q.x * step_x + q.y * step_y;
            // the edge functions are divided by the edges' lengths (pixels inside each edge)
            vec2 e0 = p1 - p0, e1 = p2 - p1, e2 = p0 - p2;
            vec3 scale = sign(area) / vec3(length(e0), length(e1), length(e2));
            vec3 step_x = -scale * vec3(e0.y, e1.y, e2.y), step_y = scale * vec3(e0.x, e1.x, e2.x);
            vec3 edge_base = scale * vec3(e0.y * p0.x - e0.x * p0.y, e1.y * p1.x - e1.x * p1.y, e2.y * p2.x - e2.x * p2.y);
            // drawable: d.z (horizon) and d . n (receiver plane) for the ray d through q; a test
            // that does not apply always passes
            vec3 n = records[uint(TILE_RECORD_VECS) * c.tile + 2u].xyz;
            bool plane = dot(n, n) > 0.0;
            vec2 lift_x = vec2(window_dx[s].z, dot(window_dx[s], n));
            vec2 lift_y = vec2(window_dy[s].z, dot(window_dy[s], n));
            vec2 lift_base = vec2(window_origin[s].z, dot(window_origin[s], n));
            if (!horizon) { lift_base.x = 1e30; lift_x.x = 0.0; lift_y.x = 0.0; }
            if (!plane) { lift_base.y = 1e30; lift_x.y = 0.0; lift_y.y = 0.0; }
            // The coverage can be written here instead of drawn when every centre in the bounds
            // is surely covered or surely not, by the rasteriser and the fragment shader alike:
            // inside all three edges by `write_margin` pixels and drawable by `window_sure`, or
            // outside one of them by as much, and depths within a factor 16 (the fragment
            // shader's interpolated position then stays far closer to the centre's ray than
            // `window_sure`).
            float z_min = min(c0.z, min(c1.z, c2.z)), z_max = max(c0.z, max(c1.z, c2.z));
            bool sure = write_coverage && z_max <= WRITE_DEPTH_RATIO * z_min;
            uint inside_mask = 0u;
            uint bit = 1u;
            keep = false;
            for (float y = first.y + 0.5; y <= last.y + 0.5 && (sure || !keep); y += 1.0) {
                vec3 edge_row = edge_base + y * step_y;
                vec2 lift_row = lift_base + y * lift_y;
                for (float x = first.x + 0.5; x <= last.x + 0.5; x += 1.0) {
                    vec3 f = edge_row + x * step_x;
                    vec2 l = lift_row + x * lift_x;
                    float inward = min(f.x, min(f.y, f.z)), lift = min(l.x, l.y);
                    keep = keep || (inward >= -pixel_margin && lift > -window_loose[s]);
                    bool inside = inward >= write_margin && lift > window_sure[s];
                    sure = sure && (inside || inward < -write_margin || lift < -window_sure[s]);
                    inside_mask |= inside ? bit : 0u;
                    bit <<= 1;
                }
            }
            if (keep && sure) {
                // write the covered centres (every writer stores 1: the order does not matter)
                vec4 tile = records[uint(TILE_RECORD_VECS) * c.tile + 1u];
                ivec2 first_pixel = ivec2(round((tile.xy - tile.zw + 1.0) * 0.5 * target_size)) + ivec2(first);
                int columns = int(span.x);
                // one pass per covered centre, none for a triangle that covers none: the GPU (and
                // llvmpipe's SIMD lanes) then run as many passes as the busiest triangle needs
                while (inside_mask != 0u) {
                    int k = findLSB(inside_mask);
                    inside_mask &= inside_mask - 1u;
                    ivec2 at = first_pixel + ivec2(k % columns, k / columns);
                    // (each channel its own target: a box's coverage never counts as real)
                    if (v0.w < 0.5) imageStore(coverage, at, vec4(1.0));
                    else imageStore(box_coverage, at, vec4(1.0));
                }
                atomicAdd(written[0], 1u);
                keep = false;
            }
        }
    }
    if (keep) {
        uint at = indirect[uint(COMMAND_WORDS) * c.command + 2u] + atomicAdd(indirect[uint(COMMAND_WORDS) * c.command], 3u);
        kept[at] = pool[base];
        kept[at + 1u] = pool[base + 1u];
        kept[at + 2u] = pool[base + 2u];
    }
}
