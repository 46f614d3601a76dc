// Pass 4c (GTAO at ao.gtao_downsample 2): depth-aware upsample of the
// half-size (AO, view depth) target, whose texel a holds the AO of full pixel
// 2a. Each pixel blends the 2x2 texels around it with bilinear weights times
// the same depth weight as the blur (ao_blur.glsl), so that AO does not bleed
// across silhouettes; where no texel is near its depth (a thin feature only
// the full grid sees) it takes the nearest-depth texel.
// Output: (AO, view depth) at full size, as ao_blur.glsl writes.
#include "common.glsl"
#include "fullscreen.glsl"

#if defined(FRAGMENT_SHADER)
uniform sampler2D u_ao;        // half size: (AO, view depth)
uniform sampler2D g_depth;
uniform float u_depth_sigma;   // relative depth difference at which the weight is e^-1/2

out vec2 o_ao;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    float z = texelFetch(g_depth, px, 0).r;
    if (z <= 0.0) { o_ao = vec2(1.0, 0.0); return; }
    ivec2 size = textureSize(u_ao, 0);
    ivec2 base = px / 2;
    vec2 f = vec2(px - base * 2) * 0.5;  // 0 on a source pixel, 1/2 between two
    float sum = 0.0, wsum = 0.0;
    float best = 1e30, best_ao = 1.0;
    for (int j = 0; j < 2; ++j) {
        for (int i = 0; i < 2; ++i) {
            float wb = (i == 0 ? 1.0 - f.x : f.x) * (j == 0 ? 1.0 - f.y : f.y);
            if (wb <= 0.0) continue;
            vec2 s = texelFetch(u_ao, min(base + ivec2(i, j), size - 1), 0).rg;
            if (s.g <= 0.0) continue;
            float dz = (s.g - z) / (u_depth_sigma * z);
            float w = wb * exp(-0.5 * dz * dz);
            sum += w * s.r;
            wsum += w;
            if (abs(s.g - z) < best) { best = abs(s.g - z); best_ao = s.r; }
        }
    }
    o_ao = vec2(wsum > 1e-3 ? sum / wsum : best_ao, z);
}
#endif
