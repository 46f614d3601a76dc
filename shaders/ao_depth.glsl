// Pass 4a'' (GTAO only): packs what GTAO reads at each depth sample into one
// texel, (view depth, occluder thickness along the view ray), so that each
// sample is one fetch: the thickness is back depth - depth (back_depth.glsl),
// u_thickness where no back surface was found, and the bias for alpha-tested
// sheets (leaves: g_vnormal.w = 1).
#include "common.glsl"
#include "fullscreen.glsl"

// 2: one texel per 2x2 block, its (0, 0) pixel (gtao.glsl's GTAO_SCALE).
#default GTAO_SCALE 1
// 2: a third channel, the view depth of the second layer (back_depth.glsl,
// LAYER 2; 0 = none).
#default LAYERS 1

#if defined(FRAGMENT_SHADER)
uniform sampler2D g_depth;
uniform sampler2D g_vnormal;
uniform sampler2D g_back_depth;
#if LAYERS == 2
uniform sampler2D g_back2_depth;
#endif
uniform float u_thickness;
uniform float u_bias;

out vec3 o_depth_thickness;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy) * GTAO_SCALE;
    float z = texelFetch(g_depth, px, 0).r;
    float zb = texelFetch(g_back_depth, px, 0).r;
    float sheet = texelFetch(g_vnormal, px, 0).w;
    float z2 = 0.0;
#if LAYERS == 2
    z2 = zb > z ? texelFetch(g_back2_depth, px, 0).r : 0.0;
#endif
    o_depth_thickness = vec3(z, sheet > 0.5 ? u_bias : (zb > z ? zb - z : u_thickness), z2);
}
#endif
