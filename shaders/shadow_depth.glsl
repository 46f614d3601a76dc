// Pass 2: shadow maps. Writes a float distance (never an 8-bit depth):
// for cube and perspective maps the distance from the light's centre, for
// orthographic maps the depth along the light's direction from u_origin.
// The hardware depth buffer only resolves visibility.
#include "common.glsl"

#default MAP_KIND MAP_CUBE
#default CUTOUT 0
#default INSTANCED 0

uniform mat4 u_view_proj;
uniform vec3 u_origin;
uniform vec3 u_direction;

#if defined(VERTEX_SHADER)
in vec3 in_position;
in vec2 in_uv;
out vec3 v_pos;
out vec2 v_uv;
#include "instancing.glsl"
void main() {
    v_pos = instance_position(in_position);
    v_uv = in_uv;
    gl_Position = u_view_proj * vec4(v_pos, 1.0);
}
#endif

#if defined(FRAGMENT_SHADER)
#if CUTOUT
#include "material.glsl"
#endif
in vec3 v_pos;
in vec2 v_uv;
out float o_distance;
void main() {
#if CUTOUT
    if (cut_out(v_uv)) discard;
#endif
#if MAP_KIND == MAP_ORTHO
    o_distance = dot(v_pos - u_origin, u_direction);
#else
    o_distance = length(v_pos - u_origin);
#endif
}
#endif
