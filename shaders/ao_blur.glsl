// Pass 4b: one direction of the separable depth- and normal-aware blur of the
// SSAO estimate. Spatial weights are a box (every tap of the noise tile counts
// the same, so the per-pixel rotation pattern averages out); the bilateral
// weights keep occlusion from bleeding across depth or orientation edges.
#include "common.glsl"
#include "fullscreen.glsl"

#default BLUR_RADIUS 4

#if defined(FRAGMENT_SHADER)
uniform sampler2D u_ao;
uniform sampler2D g_position;
uniform sampler2D g_vnormal;
uniform ivec2 u_step;          // (1, 0) or (0, 1)
uniform float u_depth_sigma;   // relative depth difference at which the weight is e^-1/2

out float o_ao;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    float z = texelFetch(g_position, px, 0).w;
    float centre = texelFetch(u_ao, px, 0).r;
    if (z <= 0.0) { o_ao = centre; return; }
    vec3 n = texelFetch(g_vnormal, px, 0).xyz;
    ivec2 size = textureSize(u_ao, 0);
    float sum = 0.0;
    float wsum = 0.0;
    for (int i = -BLUR_RADIUS; i <= BLUR_RADIUS; ++i) {
        ivec2 q = px + u_step * i;
        if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size))) continue;
        float zq = texelFetch(g_position, q, 0).w;
        if (zq <= 0.0) continue;
        float dz = (zq - z) / (u_depth_sigma * z);
        float w = exp(-0.5 * dz * dz) * pow(max(dot(n, texelFetch(g_vnormal, q, 0).xyz), 0.0), 8.0);
        sum += w * texelFetch(u_ao, q, 0).r;
        wsum += w;
    }
    o_ao = wsum > 0.0 ? sum / wsum : centre;
}
#endif
