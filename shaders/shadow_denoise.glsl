// The shadow denoiser: one direction of a separable depth-aware box blur of a
// light's (visibility, ±view depth) pairs, as ao_blur.glsl, except that a
// pixel the lighting pass marked exact (negative depth: shadow_visibility's
// `noisy` false: no blocker, umbra, or a narrow kernel whose taps all agreed)
// keeps its value. Only the penumbra, where the per-pixel rotation's noise
// lives, is averaged, so a sharp shadow's edge is not widened by the blur
// while wide soft penumbrae still are smoothed. Exact neighbours count in the
// average, so the penumbra stays centred on the edge.
#include "common.glsl"
#include "fullscreen.glsl"

#default BLUR_RADIUS 2

#if defined(FRAGMENT_SHADER)
uniform sampler2D u_vis;
uniform ivec2 u_step;          // (1, 0) or (0, 1)
uniform float u_depth_sigma;   // relative depth difference at which the weight is e^-1/2

out vec2 o_vis;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec2 centre = texelFetch(u_vis, px, 0).rg;
    float z = centre.g;
    if (z <= 0.0) { o_vis = centre; return; }
    ivec2 size = textureSize(u_vis, 0);
    float sum = 0.0;
    float wsum = 0.0;
    for (int i = -BLUR_RADIUS; i <= BLUR_RADIUS; ++i) {
        ivec2 q = clamp(px + u_step * i, ivec2(0), size - 1);
        vec2 s = texelFetch(u_vis, q, 0).rg;
        float sz = abs(s.g);
        float dz = (sz - z) / (u_depth_sigma * z);
        float w = sz > 0.0 ? exp(-0.5 * dz * dz) : 0.0;
        sum += w * s.r;
        wsum += w;
    }
    o_vis = vec2(wsum > 0.0 ? sum / wsum : centre.r, z);
}
#endif
