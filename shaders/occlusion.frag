#version 430
// Coverage only: no depth test. Fragments behind the receiver's tangent plane cannot hide
// any direction that lights the receiver, so they are discarded (exact; SPEC §4).
in vec3 v_relative;
flat in vec3 v_normal;
out float f_coverage;

void main() {
    if (dot(v_relative, v_normal) < 0.0) discard;
    f_coverage = 1.0;
}
