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
// (how far the smooth normal faces the eye, view depth): two varyings instead
// of a position and a normal, since llvmpipe's set-up of this geometry-bound
// pass pays per varying (54k triangles: 13.2 -> 12.1 ms at half size). The
// depth is affine in the position, so interpolating it is exact.
out vec2 v_facing_depth;
#include "instancing.glsl"
void main() {
    vec3 pos = instance_position(in_position);
    v_facing_depth = vec2(dot(instance_normal(in_normal), u_eye - pos), -(u_view * vec4(pos, 1.0)).z);
    gl_Position = u_view_proj * vec4(pos, 1.0);
}
#endif

#if defined(FRAGMENT_SHADER)
uniform sampler2D g_depth;
in vec2 v_facing_depth;
out vec2 o_inv_depth;
void main() {
    bool faces = v_facing_depth.x > 0.0;
    // gl_FrontFacing: counter-clockwise as drawn, i.e. the geometric normal faces the camera
    if (faces != gl_FrontFacing) discard;
    float z = v_facing_depth.y;
    float front = texelFetch(g_depth, ivec2(gl_FragCoord.xy) * FRONT_SCALE, 0).r;
    if (front <= 0.0 || z <= front * (1.0 + 1e-3)) discard;
    o_inv_depth = faces ? vec2(0.0, 1.0 / z) : vec2(1.0 / z, 0.0);
}
#endif
