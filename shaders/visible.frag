#version 430
// Writes the triangle index + 1 (0 = no geometry) into an integer target.
uniform int first_primitive;
out int f_primitive;
void main() {
    f_primitive = gl_PrimitiveID + first_primitive + 1;
}
