// Pass 4a' (GTAO only), one geometry pass for both layers GTAO knows, each
// the nearest of its kind behind the pixel's visible surface (G-buffer depth;
// fragments at or in front of it are dropped, so a single plane seen from
// behind has no back surface of its own):
//   .r  the nearest back-facing surface: how thick each occluder is along the
//       view ray (a pole is thin, a sphere or a box is not), instead of
//       assuming a height field or one thickness for everything;
//   .g  the nearest camera-facing surface (ao.gtao_layers = 2): what the
//       occluder hides, e.g. the ground under a sphere.
// Both are stored as 1 / view depth and kept by MAX blending (no depth
// test: each channel keeps its own nearest), 0 = none found (the clear
// value). "Facing" needs the winding and the smooth normal to agree (meshes
// are drawn double-sided; USD windings disagree).
#include "common.glsl"

// 1: a PointInstancer prototype drawn instanced (as in gbuffer.glsl).
#default INSTANCED 0
// Pixels of g_depth per target texel: 2 when drawn on the half-size AO grid
// (texel a sees full pixel 2a: rtcompare.gl.passes.ao.half_grid_clip).
#default FRONT_SCALE 1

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
out vec2 o_inv_depth;
void main() {
    bool faces = dot(v_nrm, u_eye - v_pos) > 0.0;
    // gl_FrontFacing: counter-clockwise as drawn, i.e. the geometric normal faces the camera
    if (faces != gl_FrontFacing) discard;
    float z = -(u_view * vec4(v_pos, 1.0)).z;
    float front = texelFetch(g_depth, ivec2(gl_FragCoord.xy) * FRONT_SCALE, 0).r;
    if (front <= 0.0 || z <= front * (1.0 + 1e-3)) discard;
    o_inv_depth = faces ? vec2(0.0, 1.0 / z) : vec2(1.0 / z, 0.0);
}
#endif
