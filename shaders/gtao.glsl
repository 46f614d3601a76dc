#version 400 core
// Pass 4a (ao.technique = "gtao"): ground-truth ambient occlusion, Jimenez,
// Wu, Pesce and Jarabo 2016, "Practical Realtime Strategies for Accurate
// Indirect Occlusion", in the form of Intel's XeGTAO.
//
// For each pixel, GTAO_SLICES planes through the view vector v (screen-space
// directions rotated per pixel by a tiled noise). In each slice the normal is
// projected (length |n_p|, angle g from v) and the depth buffer is searched
// GTAO_STEPS samples each way out to the world radius R; a sample counts when
// it is within R of the receiver (the reference's rays are R long) and above
// its tangent plane by more than the bias. The cosine-weighted measure of the
// slice's arc from v to angle h is, in closed form (the paper's eq. 10),
//     a(h) = (cos g + 2 h sin g - cos(2 h - g)) / 4,
// and with two horizons h0 <= g <= h1 GTAO's slice visibility is
// |n_p| (a(h0) + a(h1)): exactly the reference's quantity, cosine-weighted
// visibility within R, where occluders form a height field. Here each side
// of the slice is instead a 32-sector bitmask in equal a-measure (Therrien et
// al. 2023, visibility bitmasks): a sample hides the sectors between its
// front surface and its back (the nearest back surface behind that pixel,
// ao_depth.glsl), so thin occluders are thin; for a height field it is GTAO.
// The slice average is divided by the same average with nothing occluded
// (|n_p| (a(g - pi/2) + a(g + pi/2)) per slice): a ratio estimator, 1
// exactly on an open plane whatever the slice count.
// At GTAO_SCALE 2 every quantity stays in full-resolution pixels; only the
// receiver and the depth samples are the source pixels of the half-size
// (depth, thickness) target's texels.
// Output: (AO, view depth) for the depth-aware blur (ao_blur.glsl).
#include "common.glsl"
#include "fullscreen.glsl"

#default GTAO_SLICES 4
#default GTAO_STEPS 8
// 1: one GTAO texel per pixel; 2: one per 2x2 block (the block's (0, 0)
// pixel), written to a half-size target that ao_upsample.glsl brings back.
#default GTAO_SCALE 1
// 2: each depth sample also hides the sectors of the second layer behind it
// (ao_depth.glsl's third channel), taken u_thickness deep.
#default LAYERS 1

#if defined(FRAGMENT_SHADER)
uniform sampler2D g_depth;
uniform sampler2D g_vnormal;
uniform sampler2D u_depth_thickness; // (view depth, occluder thickness), ao_depth.glsl
uniform sampler2D u_noise;     // (slice rotation, step jitter) in [0, 1), tiled
uniform mat3 u_view_rotation;  // view-from-world rotation
uniform float u_radius;
uniform float u_bias;
#if LAYERS == 2
uniform float u_thickness;     // depth of a second-layer occluder (its back is unknown)
#endif

out vec2 o_ao;

// acos(c) - c sqrt(1 - c^2), twice the area of the unit disk's segment beyond
// the chord at c: for c >= 0, x^(3/2) g(x) with x = 1 - c and g a cubic fitted
// to 5e-5 (g(0) = 4 sqrt(2) / 3, g(1) = pi / 2), one square root; f(-c) = pi - f(c).
float segment2(float c) {
    float x = 1.0 - abs(c);
    float r = x * sqrt(x) * (1.88565795 + x * (-0.28360203 + x * (-0.02209761 + x * -0.0091122)));
    return c >= 0.0 ? r : PI - r;
}

// Cosine-weighted measure of the slice's arc from v (angle 0) to angle h,
// for a normal at angle g in the slice: the paper's closed form
// (cos g + 2 h sin g - cos(2 h - g)) / 4 (>= 0 on either side), from h's cosine c:
// with cos(2h - g) = (2c^2 - 1) cos g + 2 c sin h sin g it is
// ((1 - c^2) cos g + sgn sin g (acos c - c sqrt(1 - c^2))) / 2. cs = (cos g, sin g).
// (maths.gtao_arc is the closed form; segment2() replaced an acos approximation
// that was 9e-3 off in this measure and cost a second square root.)
float arc_c(float c, float sgn, vec2 cs) {
    return 0.5 * (cs.x * (1.0 - c * c) + sgn * cs.y * segment2(c));
}

// Occluded sectors of one side of the slice as a 32-bit mask over equal
// cosine-weighted measure (u = arc(theta) / arc(edge)): each depth sample
// within R hides the angles between its front surface and a point
// `u_thickness` behind it (Therrien et al. 2023's visibility bitmask, so that
// thin occluders are not taken as infinitely deep height fields).
// `edge_c` is the cosine of the hemisphere's edge on this side, `inv_edge`
// 1 / arc(edge).
// `ks`, `ko`: a pixel centre's view ray (x, y per unit depth) = frag * ks + ko.
uint side_mask(vec2 fc, vec3 p, vec3 n, vec3 v, vec2 dir, float sgn, vec2 cs, float edge_c, float inv_edge, float r_px, float jitter, vec2 ks, vec2 ko) {
    uint bits = 0u;
    float r2 = u_radius * u_radius;
    float u_prev = -1.0;  // front of the previous sample, when it was an occluder
    float t_prev = 0.0;   // its thickness
    float z_prev = 0.0;
    for (int j = 0; j < GTAO_STEPS; ++j) {
        // Offsets from 1 texel to r_px, squared spacing: occluders near the
        // receiver (creases) matter most for the cosine-weighted integral.
        float t = (float(j) + jitter) * (1.0 / float(GTAO_STEPS));
        vec2 frag = fc + dir * mix(float(GTAO_SCALE), r_px, t * t);
        if (any(lessThan(frag, vec2(0.0))) || any(greaterThanEqual(frag, u_frame_size))) break;
        ivec2 ta = ivec2(frag) / GTAO_SCALE;
        ivec2 tp = ta * GTAO_SCALE;  // the texel's source pixel
        vec3 zt = texelFetch(u_depth_thickness, ta, 0).rgb;
        float zq = zt.r;
        if (zq <= 0.0) { u_prev = -1.0; continue; }  // background: nothing there
        vec3 ray = vec3((vec2(tp) + 0.5) * ks + ko, -1.0);  // view_position() per unit depth
        vec3 q = ray * zq;
        vec3 d = q - p;
        float d2 = dot(d, d);
#if LAYERS == 2
        if (zt.b > 0.0) {
            vec3 d2f = ray * zt.b - p;
            float l2 = dot(d2f, d2f);
            if (l2 < r2 && dot(d2f, n) > u_bias) {
                vec3 d2b = ray * (zt.b + u_thickness) - p;
                float c2f = max(clamp(dot(d2f, v) * inversesqrt(l2), -1.0, 1.0), edge_c);
                float c2b = max(clamp(dot(d2b, v) * inversesqrt(dot(d2b, d2b)), -1.0, 1.0), edge_c);
                float u2f = clamp(arc_c(c2f, sgn, cs) * inv_edge, 0.0, 1.0);
                float u2b = clamp(arc_c(c2b, sgn, cs) * inv_edge, 0.0, 1.0);
                float lo2 = min(u2f, u2b), hi2 = max(u2f, u2b);
                uint first2 = uint(clamp(floor(lo2 * 32.0), 0.0, 32.0));
                uint count2 = uint(clamp(ceil((hi2 - lo2) * 32.0), 0.0, 32.0 - float(first2)));
                uint run2 = count2 >= 32u ? 0xFFFFFFFFu : (1u << count2) - 1u;
                bits |= first2 >= 32u ? 0u : run2 << first2;
            }
        }
#endif
        if (d2 >= r2 || dot(d, n) <= u_bias) { u_prev = -1.0; continue; }
        // The occluder spans the pixel's ray from its front to the nearest
        // back surface behind it (ao_depth.glsl).
        float thick = zt.g;
        vec3 db = ray * (zq + thick) - p;
        // Angles beyond the hemisphere's edge (cosine below edge_c) clamp to it.
        float cf = max(clamp(dot(d, v) * inversesqrt(d2), -1.0, 1.0), edge_c);
        float cb = max(clamp(dot(db, v) * inversesqrt(dot(db, db)), -1.0, 1.0), edge_c);
        float uf = clamp(arc_c(cf, sgn, cs) * inv_edge, 0.0, 1.0);
        float ub = clamp(arc_c(cb, sgn, cs) * inv_edge, 0.0, 1.0);
        float lo = min(uf, ub), hi = max(uf, ub);
        // Successive occluders closer in depth than the thinner one is thick
        // are one body: it also hides the sector between them (the steps
        // are sparse; a sphere or a wall is not a row of slabs).
        if (u_prev >= 0.0 && abs(zq - z_prev) < min(thick, t_prev)) {
            lo = min(lo, u_prev);
            hi = max(hi, u_prev);
        }
        u_prev = uf;
        t_prev = thick;
        z_prev = zq;
        uint first = uint(clamp(floor(lo * 32.0), 0.0, 32.0));
        uint count = uint(clamp(ceil((hi - lo) * 32.0), 0.0, 32.0 - float(first)));
        uint run = count >= 32u ? 0xFFFFFFFFu : (1u << count) - 1u;
        bits |= first >= 32u ? 0u : run << first;
    }
    return bits;
}

void main() {
    ivec2 a = ivec2(gl_FragCoord.xy);
    ivec2 px = a * GTAO_SCALE;
    vec2 fc = vec2(px) + 0.5;
    float depth = texelFetch(g_depth, px, 0).r;
    if (depth <= 0.0) { o_ao = vec2(1.0, 0.0); return; }
    vec3 p = view_position(fc, depth);
    vec3 n = normalize(u_view_rotation * texelFetch(g_vnormal, px, 0).xyz);
    vec3 v = normalize(-p);
    vec2 noise = texelFetch(u_noise, a % textureSize(u_noise, 0), 0).rg;
    // R in pixels at the receiver's depth (square pixels: either axis).
    float r_px = u_radius * u_proj_scale.y * 0.5 * u_frame_size.y / depth;
    vec2 ks = 2.0 / (u_frame_size * u_proj_scale);
    vec2 ko = -1.0 / u_proj_scale;
    float vis = 0.0;
    float open = 0.0;
    for (int s = 0; s < GTAO_SLICES; ++s) {
        float phi = PI * (float(s) + noise.r) / float(GTAO_SLICES);
        vec2 dir = vec2(cos(phi), sin(phi));
        // The view-space direction whose projection moves along `dir`.
        vec3 d3 = normalize(vec3(dir / (u_proj_scale * u_frame_size), 0.0));
        vec3 ortho = d3 - dot(d3, v) * v;
        vec3 axis = normalize(cross(ortho, v));
        vec3 np = n - axis * dot(n, axis);
        float np_len = length(np);
        if (np_len < 1e-6) continue;
        float cos_g = clamp(dot(np, v) / np_len, 0.0, 1.0);
        float g = (dot(ortho, np) < 0.0 ? -1.0 : 1.0) * acos(cos_g);
        // Each side: the arc from v to the hemisphere's edge (angle g +- pi/2,
        // cosine -+sin g), less its occluded sectors.
        vec2 cs = vec2(cos_g, sin(g));
        float w1 = 0.25 * (cos_g + 2.0 * (g + 0.5 * PI) * cs.y + cos_g);
        float w0 = 0.25 * (cos_g + 2.0 * (g - 0.5 * PI) * cs.y + cos_g);
        uint m1 = side_mask(fc, p, n, v, dir, 1.0, cs, -cs.y, 1.0 / max(w1, 1e-9), r_px, noise.g, ks, ko);
        uint m0 = side_mask(fc, p, n, v, -dir, -1.0, cs, cs.y, 1.0 / max(w0, 1e-9), r_px, noise.g, ks, ko);
        vis += np_len * (w1 * (1.0 - float(bitCount(m1)) / 32.0) + w0 * (1.0 - float(bitCount(m0)) / 32.0));
        open += np_len * (w1 + w0);
    }
    o_ao = vec2(open > 0.0 ? clamp(vis / open, 0.0, 1.0) : 1.0, depth);
}
#endif
