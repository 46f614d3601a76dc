// Pass 4a' (GTAO only): view depth of the nearest back-facing surface behind
// each pixel's visible surface, so that GTAO knows how thick each occluder
// is along the view ray (a pole is thin, a sphere or a box is not) instead of
// assuming a height field or one thickness for everything. "Back-facing"
// uses the smooth normal (meshes are drawn double-sided; USD windings
// disagree), and fragments at or in front of the visible surface
// (G-buffer depth) are dropped, so a single plane seen from behind has no
// back surface of its own. 0 = none found (the clear value).
#include "common.glsl"

// 1: a PointInstancer prototype drawn instanced (as in gbuffer.glsl).
#default INSTANCED 0
// 2: the second layer instead: the nearest camera-facing surface behind the
// back surface of layer 1 (g_depth is then back_depth; 0 where it found none).
#default LAYER 1

uniform mat4 u_view_proj;
uniform mat4 u_view;
uniform vec3 u_eye;

#if defined(VERTEX_SHADER)
in vec3 in_position;
in vec3 in_normal;
out vec3 v_pos;
out vec3 v_nrm;
#include "instancing.glsl"
void main() {
    v_pos = instance_position(in_position);
    v_nrm = instance_normal(in_normal);
    gl_Position = u_view_proj * vec4(v_pos, 1.0);
}
#endif

#if defined(FRAGMENT_SHADER)
uniform sampler2D g_depth;
in vec3 v_pos;
in vec3 v_nrm;
out float o_back;
void main() {
#if LAYER == 2
    if (dot(v_nrm, u_eye - v_pos) <= 0.0) discard;  // faces away
#else
    if (dot(v_nrm, u_eye - v_pos) > 0.0) discard;  // faces the camera
#endif
    float z = -(u_view * vec4(v_pos, 1.0)).z;
    float front = texelFetch(g_depth, ivec2(gl_FragCoord.xy), 0).r;
    if (front <= 0.0 || z <= front * (1.0 + 1e-3)) discard;
    o_back = z;
}
#endif
