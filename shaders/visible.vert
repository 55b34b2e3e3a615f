#version 430
// Visible-surface pass (SPEC §6): z-buffer from the camera. Positions are relative to the
// camera (metres) so that float32 keeps its precision far from the origin.
in vec3 in_position;
uniform mat4 view_projection;
out vec3 v_position;
void main() {
    v_position = in_position;
    gl_Position = view_projection * vec4(in_position, 1.0);
}
