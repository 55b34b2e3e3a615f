#version 430
// Visible-surface pass (paper §6): z-buffer from the camera. Positions are relative to the
// camera (metres) so that float32 keeps its precision far from the origin.
in vec3 in_position;
in vec2 in_uv;      // texture coordinates ((0, 0) = the image's bottom left)
in vec3 in_colour;  // linear vertex colour (1 where the file has none)
uniform mat4 view_projection;
out vec3 v_position;
out vec2 v_uv;
out vec3 v_colour;
void main() {
    v_position = in_position;
    v_uv = in_uv;
    v_colour = in_colour;
    gl_Position = view_projection * vec4(in_position, 1.0);
}
