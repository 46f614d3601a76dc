// Pass 4a'' (GTAO only): packs what GTAO reads at each depth sample into one
// texel, (view depth, occluder thickness along the view ray), so that each
// sample is one fetch: the thickness is back depth - depth (back_depth.glsl),
// u_thickness where no back surface was found, and the bias for alpha-tested
// sheets (leaves: g_vnormal.w = 1).
#include "common.glsl"
#include "fullscreen.glsl"

// 2: one texel per 2x2 block, its (0, 0) pixel (gtao.glsl's GTAO_SCALE).
#default GTAO_SCALE 1
// 2: a third channel, the view depth of the second layer (back_depth.glsl's
// .g; 0 = none).
#default LAYERS 1

#if defined(FRAGMENT_SHADER)
uniform sampler2D g_depth;
uniform sampler2D g_vnormal;
uniform sampler2D g_back_depth;   // (1 / back depth, 1 / second-layer depth), 0 = none
uniform float u_thickness;
uniform float u_bias;

out vec3 o_depth_thickness;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy) * GTAO_SCALE;
    float z = texelFetch(g_depth, px, 0).r;
    // the back surfaces are drawn on this grid (back_depth.glsl)
    vec2 inv = texelFetch(g_back_depth, ivec2(gl_FragCoord.xy), 0).rg;
    float zb = inv.r > 0.0 ? 1.0 / inv.r : 0.0;
    float sheet = texelFetch(g_vnormal, px, 0).w;
    float z2 = 0.0;
#if LAYERS == 2
    // The second layer lies behind the back surface. A camera-facing surface
    // found in front of that is inside or through the occluder (the ground
    // under a box sunk into it): the layer is then taken to start at the
    // back surface (measured on crevices: 0.9770 SSIM, as when a second
    // geometry pass found the surface behind the back one; 0.9745 with none).
    float zs = inv.g > 0.0 ? 1.0 / inv.g : 0.0;
    z2 = zb > z && zs > z ? max(zs, zb) : 0.0;
#endif
    o_depth_thickness = vec3(z, sheet > 0.5 ? u_bias : (zb > z ? zb - z : u_thickness), z2);
}
#endif
