#version 430
// G-buffer: position relative to the camera (m), geometric normal (world), material, object
// and primitive ids (primitive + 1; 0 = no geometry), the base colour (linear diffuse
// reflectance: material factor x vertex colour x texture) and the texture coordinates.
// Per-triangle data come from storage buffers indexed by gl_PrimitiveID.
// WRAP_PAIRS and NO_TEXTURE are defined by lumiscape.gpu.constants.
layout(std430, binding = BINDING_TRIANGLE_NORMALS) readonly buffer TriangleNormals { vec4 triangle_normal[]; };
layout(std430, binding = BINDING_TRIANGLE_IDS) readonly buffer TriangleIds { ivec2 triangle_ids[]; };  // material, object
struct Material {
    vec4 diffuse;   // rgb: linear reflectance factor
    ivec4 texture;  // x: layer of base_colour_textures or NO_TEXTURE; y, z: wrap mode of s, t
};
layout(std430, binding = BINDING_MATERIALS) readonly buffer Materials { Material materials[]; };
// Every texture, resampled to one size, in one texture array: one draw for the whole scene.
// The array is bound once per pair of wrap modes (s, t), each unit with a sampler of those
// modes, so that GL clamps or mirrors at every mipmap level: unit 3 * wrap_s + wrap_t.
uniform sampler2DArray base_colour_textures[WRAP_PAIRS];
in vec3 v_position;
in vec2 v_uv;
in vec3 v_colour;
layout(location = 0) out int f_primitive;
layout(location = 1) out vec4 f_position;
layout(location = 2) out vec4 f_normal;
layout(location = 3) out ivec2 f_ids;
layout(location = 4) out vec4 f_albedo;
layout(location = 5) out vec2 f_uv;

vec4 base_colour_texel(int pair, vec3 st, vec2 dx, vec2 dy) {
    // a sampler array is indexed by constants only where the index varies within a draw
    switch (pair) {
        case 0: return textureGrad(base_colour_textures[0], st, dx, dy);
        case 1: return textureGrad(base_colour_textures[1], st, dx, dy);
        case 2: return textureGrad(base_colour_textures[2], st, dx, dy);
        case 3: return textureGrad(base_colour_textures[3], st, dx, dy);
        case 4: return textureGrad(base_colour_textures[4], st, dx, dy);
        case 5: return textureGrad(base_colour_textures[5], st, dx, dy);
        case 6: return textureGrad(base_colour_textures[6], st, dx, dy);
        case 7: return textureGrad(base_colour_textures[7], st, dx, dy);
        default: return textureGrad(base_colour_textures[8], st, dx, dy);
    }
}

void main() {
    ivec2 ids = triangle_ids[gl_PrimitiveID];
    Material m = materials[ids.x];
    vec3 colour = m.diffuse.rgb * v_colour;
    if (m.texture.x != NO_TEXTURE) {
        int pair = 3 * m.texture.y + m.texture.z;
        colour *= base_colour_texel(pair, vec3(v_uv, float(m.texture.x)), dFdx(v_uv), dFdy(v_uv)).rgb;
    }
    f_primitive = gl_PrimitiveID + 1;
    f_position = vec4(v_position, 1.0);
    f_normal = vec4(triangle_normal[gl_PrimitiveID].xyz, 0.0);
    f_ids = ids;
    f_albedo = vec4(colour, 1.0);
    f_uv = v_uv;
}
