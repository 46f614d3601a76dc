// Pass 4a: SSAO estimating the reference's quantity: cosine-weighted
// hemisphere visibility within a world radius R (1 = open).
//
// AO_SAMPLES cosine-distributed directions (maths.cosine_hemisphere_kernel)
// around the smooth normal, rotated per pixel by a tiled noise; each
// direction's ray is marched in AO_STEPS steps up to R. A step is blocked
// when it lies behind the depth buffer by less than R (range check: the
// depth buffer is taken as solid for R behind each visible surface, so a
// foreground object far in front of the receiver does not occlude it). The fraction of unblocked rays is the estimate. Everything
// runs in view space, where projecting a point is two multiplies and a divide.
// Output: (AO, view depth) for the bilateral blur.
#include "common.glsl"
#include "fullscreen.glsl"

#default AO_SAMPLES 16
#default AO_STEPS 4
// 2: one texel per 2x2 block, the AO of its (0, 0) pixel (ao.ssao_downsample;
// ao_upsample.glsl brings it back to full size).
#default AO_SCALE 1

#if defined(FRAGMENT_SHADER)
uniform sampler2D g_depth;
uniform sampler2D g_vnormal;
uniform sampler2D u_noise;     // (rotation, step jitter) in [0, 1), tiled
uniform vec3 u_kernel[AO_SAMPLES];
uniform mat3 u_view_rotation;  // view-from-world rotation
uniform float u_radius;
uniform float u_bias;
uniform float u_thickness;     // the depth buffer counts as solid this far behind each surface

out vec2 o_ao;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy) * AO_SCALE;
    float depth = texelFetch(g_depth, px, 0).r;
    if (depth <= 0.0) { o_ao = vec2(1.0, 0.0); return; }
    vec3 p = view_position(vec2(px) + 0.5, depth);
    vec3 n = u_view_rotation * texelFetch(g_vnormal, px, 0).xyz;
    // the rotation tile is laid on the AO grid, where the blur averages it
    vec2 noise = texelFetch(u_noise, ivec2(gl_FragCoord.xy) % textureSize(u_noise, 0), 0).rg;
    vec3 t, b;
    basis(n, t, b);
    float a = 6.28318530718 * noise.r;
    float c = cos(a), s = sin(a);
    vec3 rt = c * t + s * b;
    vec3 rb = -s * t + c * b;
    vec3 origin = p + n * u_bias;
    float open = 0.0;
    ivec2 last = textureSize(g_depth, 0) - 1;
    for (int i = 0; i < AO_SAMPLES; ++i) {
        vec3 k = u_kernel[i];
        vec3 dir = rt * k.x + rb * k.y + n * k.z;
        // Branch-free (llvmpipe runs every lane through both sides of a branch anyway,
        // and pays for the masks): a step counts while every step before it was on the
        // frame (the march stops at the frame's edge) and where the depth buffer has
        // geometry; the ray is blocked from its first step behind a surface. The same
        // steps and values as breaking out of the loop, so the same AO bit for bit.
        bool live = true;
        bool blocked = false;
        for (int j = 0; j < AO_STEPS; ++j) {
            // Jittered steps R (j + 1 - h) / AO_STEPS, h in [0, 1), except the last,
            // which is at R exactly: behind a thick occluder (a wall, the floor)
            // the end point is hidden whatever the hit distance below R, so
            // the estimate has no falloff; earlier steps catch thin occluders.
            float dist = j == AO_STEPS - 1 ? u_radius : u_radius * (float(j) + 1.0 - noise.g) / float(AO_STEPS);
            vec3 q = origin + dir * dist;
            vec2 frag;
            bool on = view_to_frag(q, frag);
            live = live && on;
            // off the frame the texel is clamped and its depth not used
            float zq = texelFetch(g_depth, clamp(ivec2(frag), ivec2(0), last), 0).r;
            float behind = -q.z - zq;
            blocked = blocked || (live && zq > 0.0 && behind > u_bias && behind < u_thickness);
        }
        open += blocked ? 0.0 : 1.0;
    }
    o_ao = vec2(open / float(AO_SAMPLES), depth);
}
#endif
