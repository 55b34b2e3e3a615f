#version 430
// Coverage only: no depth test. Fragments behind the receiver's tangent plane cannot hide
// any direction that lights the receiver, so they are discarded (exact; paper §3).
// Two targets (occlusion.py): 0 real polygons; 1 bounding boxes standing in for small nodes.
in vec3 v_relative;
flat in vec3 v_normal;
flat in float v_proxy;
layout(location = 0) out float f_real;
layout(location = 1) out float f_box;

// With `horizon` set (skylight passes), fragments below the eye's horizontal plane are
// discarded too: the ground occludes those directions and no sky element's energy lies there.
uniform bool horizon;

void main() {
    // A little in front of the plane (cos > FRONT_COSINE, half of eq. 1's threshold), so that
    // every sample eq. 1 counts is drawn despite float32 rounding.
    // A zero normal means no receiver plane (diagnostic passes).
    if (dot(v_normal, v_normal) > 0.0 && dot(v_relative, v_normal) < FRONT_COSINE * length(v_relative)) discard;
    if (horizon && v_relative.z < 0.0) discard;
    f_real = v_proxy > 0.5 ? 0.0 : 1.0;
    f_box = v_proxy > 0.5 ? 1.0 : 0.0;
}
