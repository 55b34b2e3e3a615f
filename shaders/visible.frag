#version 430
// G-buffer: position relative to the camera (m), geometric normal (world), material, object
// and primitive ids (primitive + 1; 0 = no geometry), the base colour (linear diffuse
// reflectance: material factor x vertex colour x texture) and the texture coordinates.
// Per-triangle data come from storage buffers indexed by gl_PrimitiveID.
// WRAP_REPEAT, WRAP_CLAMP, WRAP_MIRROR and NO_TEXTURE are defined by lumiscape.visible.
layout(std430, binding = 0) readonly buffer TriangleNormals { vec4 triangle_normal[]; };
layout(std430, binding = 1) readonly buffer TriangleIds { ivec2 triangle_ids[]; };  // material, object
struct Material {
    vec4 diffuse;   // rgb: linear reflectance factor
    ivec4 texture;  // x: layer of base_colour_textures or NO_TEXTURE; y, z: wrap mode of s, t
};
layout(std430, binding = 2) readonly buffer Materials { Material materials[]; };
// Every texture, resampled to one size, in one array: one draw for the whole scene. The
// sampler repeats; clamp and mirror are applied to the coordinates here, per texture.
uniform sampler2DArray base_colour_textures;
uniform vec2 texel_half;  // half a texel of the array, in texture coordinates
in vec3 v_position;
in vec2 v_uv;
in vec3 v_colour;
layout(location = 0) out int f_primitive;
layout(location = 1) out vec4 f_position;
layout(location = 2) out vec4 f_normal;
layout(location = 3) out ivec2 f_ids;
layout(location = 4) out vec4 f_albedo;
layout(location = 5) out vec2 f_uv;

float wrapped(float x, int mode, float half_texel) {
    if (mode == WRAP_REPEAT) return x;  // the sampler repeats, filtering across the seam
    if (mode == WRAP_MIRROR) {
        float m = mod(x, 2.0);
        x = m > 1.0 ? 2.0 - m : m;
    }
    return clamp(x, half_texel, 1.0 - half_texel);  // clamp to the edge texels' centres
}

void main() {
    ivec2 ids = triangle_ids[gl_PrimitiveID];
    Material m = materials[ids.x];
    vec3 colour = m.diffuse.rgb * v_colour;
    if (m.texture.x != NO_TEXTURE) {
        vec2 st = vec2(wrapped(v_uv.x, m.texture.y, texel_half.x), wrapped(v_uv.y, m.texture.z, texel_half.y));
        // derivatives of the unwrapped coordinates: the mip level stays smooth across seams
        colour *= textureGrad(base_colour_textures, vec3(st, float(m.texture.x)), dFdx(v_uv), dFdy(v_uv)).rgb;
    }
    f_primitive = gl_PrimitiveID + 1;
    f_position = vec4(v_position, 1.0);
    f_normal = vec4(triangle_normal[gl_PrimitiveID].xyz, 0.0);
    f_ids = ids;
    f_albedo = vec4(colour, 1.0);
    f_uv = v_uv;
}
