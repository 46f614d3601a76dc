// Pass 4b: one direction of the separable depth-aware blur of the SSAO
// estimate, and the shadow denoiser's on a light's (visibility, ±depth) pairs.
// Input and output are (value, view depth) pairs, so each tap is one fetch.
// Spatial weights are a box (every pixel of the noise tile counts the same, so
// the per-pixel rotation pattern averages out); the bilateral weight keeps
// occlusion from bleeding across depth discontinuities. A pixel whose depth is
// <= 0 keeps its value: background (0), or a shadow the lighting pass marked
// exact (negative depth: no blocker, umbra, or a narrow kernel whose taps all
// agreed), so a sharp shadow edge is not widened. Such marked neighbours still
// count at |depth|, so a penumbra stays centred on its edge. AO depths are
// never negative, so for AO the abs() changes nothing.
#include "common.glsl"
#include "fullscreen.glsl"

#default BLUR_RADIUS 2

#if defined(FRAGMENT_SHADER)
uniform sampler2D u_ao;
uniform ivec2 u_step;          // (1, 0) or (0, 1)
uniform float u_depth_sigma;   // relative depth difference at which the weight is e^-1/2

out vec2 o_ao;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec2 centre = texelFetch(u_ao, px, 0).rg;
    float z = centre.g;
    if (z <= 0.0) { o_ao = centre; return; }
    ivec2 size = textureSize(u_ao, 0);
    float sum = 0.0;
    float wsum = 0.0;
    for (int i = -BLUR_RADIUS; i <= BLUR_RADIUS; ++i) {
        ivec2 q = clamp(px + u_step * i, ivec2(0), size - 1);
        vec2 s = texelFetch(u_ao, q, 0).rg;
        float sz = abs(s.g);
        float dz = (sz - z) / (u_depth_sigma * z);
        float w = sz > 0.0 ? exp(-0.5 * dz * dz) : 0.0;
        sum += w * s.r;
        wsum += w;
    }
    o_ao = vec2(wsum > 0.0 ? sum / wsum : centre.r, z);
}
#endif
