#version 430
// G-buffer: position relative to the camera (m), geometric normal (world), material, object
// and primitive ids (primitive + 1; 0 = no geometry). Per-triangle data come from storage
// buffers indexed by gl_PrimitiveID.
layout(std430, binding = 0) readonly buffer TriangleNormals { vec4 triangle_normal[]; };
layout(std430, binding = 1) readonly buffer TriangleIds { ivec2 triangle_ids[]; };  // material, object
in vec3 v_position;
layout(location = 0) out int f_primitive;
layout(location = 1) out vec4 f_position;
layout(location = 2) out vec4 f_normal;
layout(location = 3) out ivec2 f_ids;
void main() {
    f_primitive = gl_PrimitiveID + 1;
    f_position = vec4(v_position, 1.0);
    f_normal = vec4(triangle_normal[gl_PrimitiveID].xyz, 0.0);
    f_ids = triangle_ids[gl_PrimitiveID];
}
