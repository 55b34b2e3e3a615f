#version 430
// Occlusion pass (paper §3): one instance per (calculation point, view volume) tile.
// The eye sits at the (lifted) calculation point; the view volume's window is mapped into
// the instance's tile of the framebuffer and clipped to it with four clip distances; a fifth
// clips at the near plane. Positions are metres in the scene frame (world minus origin).
in vec4 in_position;  // xyz scene frame, w = 1 for small-node proxy boxes
in vec4 in_eye;      // eye position (scene frame), view-volume index
in vec4 in_tile;     // tile centre in NDC (x, y), tile half size in NDC (x, y)
in vec4 in_normal;   // receiver normal (world), unused w

uniform mat3 projections[VOLUME_SLOTS];  // world -> (x w, y w, w) of each view volume's window
uniform float near;           // near plane, metres along the volume's axis

out vec3 v_relative;
flat out vec3 v_normal;
flat out float v_proxy;
out float gl_ClipDistance[CLIP_DISTANCES];

void main() {
    vec3 q = in_position.xyz - in_eye.xyz;
    vec3 c = projections[int(in_eye.w + 0.5)] * q;
    gl_ClipDistance[0] = c.z - c.x;
    gl_ClipDistance[1] = c.z + c.x;
    gl_ClipDistance[2] = c.z - c.y;
    gl_ClipDistance[3] = c.z + c.y;
    gl_ClipDistance[4] = c.z - near;
    gl_Position = vec4(in_tile.x * c.z + in_tile.z * c.x, in_tile.y * c.z + in_tile.w * c.y, 0.0, c.z);
    v_relative = q;
    v_normal = in_normal.xyz;
    v_proxy = in_position.w;
}
