// Pass 3b (PCF/PCSS with shadows.denoise_radius > 0): add one light, whose
// visibility was denoised, into the blended lighting targets, exactly as
// lighting.glsl does without SPLIT:
//   o_shading += (radiance, w),  o_direct += (radiance V, w V),
// V the denoised shadow-map visibility times the (exact) facet term.
#include "common.glsl"
#include "fullscreen.glsl"

#if defined(FRAGMENT_SHADER)
uniform sampler2D u_light;       // (radiance, w) of this light
uniform sampler2D u_visibility;  // (denoised V, view depth)
uniform sampler2D u_facet;       // the lighting pass's (V, ±depth, facet term, 0), not denoised

layout(location = 0) out vec4 o_shading;
layout(location = 1) out vec4 o_direct;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec4 l = texelFetch(u_light, px, 0);
    if (l.a <= 0.0 && l.r + l.g + l.b <= 0.0) discard;
    float v = texelFetch(u_visibility, px, 0).r * texelFetch(u_facet, px, 0).b;
    o_shading = l;
    o_direct = vec4(l.rgb * v, l.a * v);
}
#endif
