// Pass 4a: SSAO estimating the reference's quantity: cosine-weighted
// hemisphere visibility within a world radius R (1 = open).
//
// AO_SAMPLES cosine-distributed directions (maths.cosine_hemisphere_kernel)
// around the smooth normal, rotated per pixel by a tiled noise; each
// direction's ray is marched in AO_STEPS steps up to R. A step is blocked
// when it lies behind the depth buffer *and* the surface in front of it is
// within R of the receiver (range check: a foreground object far away does
// not occlude). The fraction of unblocked rays is the estimate.
#include "common.glsl"
#include "fullscreen.glsl"

#default AO_SAMPLES 16
#default AO_STEPS 4

#if defined(FRAGMENT_SHADER)
uniform sampler2D g_position;
uniform sampler2D g_vnormal;
uniform sampler2D u_noise;     // (rotation, step jitter) in [0, 1), tiled
uniform vec3 u_kernel[AO_SAMPLES];
uniform mat4 u_view_proj;
uniform float u_radius;
uniform float u_bias;

out float o_ao;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec4 pos = texelFetch(g_position, px, 0);
    if (pos.w <= 0.0) { o_ao = 1.0; return; }
    ivec2 size = textureSize(g_position, 0);
    vec3 n = texelFetch(g_vnormal, px, 0).xyz;
    vec2 noise = texelFetch(u_noise, px % textureSize(u_noise, 0), 0).rg;
    vec3 t, b;
    basis(n, t, b);
    float a = 6.28318530718 * noise.r;
    float c = cos(a), s = sin(a);
    vec3 rt = c * t + s * b;
    vec3 rb = -s * t + c * b;
    vec3 origin = pos.xyz + n * u_bias;
    float radius2 = u_radius * u_radius;
    float open = 0.0;
    for (int i = 0; i < AO_SAMPLES; ++i) {
        vec3 k = u_kernel[i];
        vec3 dir = rt * k.x + rb * k.y + n * k.z;
        bool blocked = false;
        for (int j = 0; j < AO_STEPS; ++j) {
            // Steps at R (j + h) / AO_STEPS with h in (0, 1]: the last one reaches R.
            float dist = u_radius * (float(j) + 1.0 - noise.g) / float(AO_STEPS);
            vec4 clip = u_view_proj * vec4(origin + dir * dist, 1.0);
            if (clip.w <= 0.0) break;
            vec2 uv = clip.xy / clip.w * 0.5 + 0.5;
            if (any(lessThan(uv, vec2(0.0))) || any(greaterThanEqual(uv, vec2(1.0)))) break;
            vec4 q = texelFetch(g_position, ivec2(uv * vec2(size)), 0);
            if (q.w <= 0.0) continue;
            vec3 dq = q.xyz - pos.xyz;
            // clip.w is the sample's view depth (perspective projection).
            if (clip.w > q.w + u_bias && dot(dq, dq) < radius2) { blocked = true; break; }
        }
        open += blocked ? 0.0 : 1.0;
    }
    o_ao = open / float(AO_SAMPLES);
}
#endif
