#version 400 core
// Pass 3 (GLSL 4.00 for the blocker search's textureGather): direct lighting from one light, added (blended) into two targets:
//   o_shading = (unshadowed radiance,  w)      w = luminance of the unshadowed irradiance
//   o_direct  = (shadowed radiance,    w * V)  V = shadow visibility (map x facet)
// so that visibility = sum(w V) / sum(w) is weighted by each light's contribution.
// As in the reference, w uses the smooth (interpolated, not normal-mapped)
// normal; the normal map only changes the shading.
//
// Units (DESIGN.md, "Radiometry"): sphere light I = L pi r^2 and E = I cos / d^2
// (cos smoothed across the horizon while the light's disk straddles it);
// disk/rect lights as points of intensity L A cos(theta_light); distant light E cos.
// V = shadow_visibility() (the shadow map), the lesser of it and
// contact_visibility() (screen-space rays, PCSS penumbrae only) and
// horizon_visibility() (the screen-space horizon, PCSS on grazed receivers
// only, which then stands for the blockers within u_horizon_length: the map
// leaves those out), times facet_shadow() (the receiver's own triangle);
// or, ray-traced, traced_visibility() (raytrace.glsl) alone.
// BRDF (SHADING_MODEL): blinn_phong: kd / pi + F (n + 8) / (8 pi) (N.H)^n, n from
// roughness (maths.blinn_phong_exponent); ggx: Burley's diffuse + Cook-Torrance
// F D G / (4 N.L N.V) with the GGX D and separable Smith G (maths.ggx_* ; the
// Disney/principled BRDF the references use, without sheen and clearcoat).
#include "common.glsl"
#include "fullscreen.glsl"

#default LIGHT_KIND LIGHT_SPHERE
#default FRESNEL 1
#default SHADING_MODEL SHADING_BLINN_PHONG
// PCSS only: rays to CONTACT_RAYS points of the light's disk marched
// CONTACT_STEPS steps through the depth buffer (pcss.contact_*); 0 = off.
#default CONTACT_RAYS 0
#default CONTACT_STEPS 8
// PCSS only: the screen-space horizon towards the light, HORIZON_STEPS depth
// samples on receivers the light grazes (pcss.horizon_*); 0 = off.
#default HORIZON_STEPS 0
// SPLIT 1: write (radiance, w) and (V, ±view depth) unblended, so that V can be
// denoised (ao_blur.glsl; depth < 0: V is exact, leave it) before
// light_accumulate.glsl adds the light in.
#default SPLIT 0

#if defined(FRAGMENT_SHADER)
#include "shadow_lookup.glsl"

uniform sampler2D g_depth;
uniform sampler2D g_normal;    // (shading normal, face normal octahedral x)
uniform sampler2D g_kd;
uniform sampler2D g_f0;        // (F0, face normal octahedral y)
uniform sampler2D g_vnormal;
uniform vec3 u_eye;
uniform vec3 u_light_pos;
uniform vec3 u_light_dir;      // distant: travel direction; disk/rect: emission normal
uniform vec3 u_light_power;    // sphere/disk/rect: intensity W/sr (disk/rect: on-axis); distant: irradiance
#if SHADING_MODEL == SHADING_BLINN_PHONG
uniform float u_exponent_min;
uniform float u_exponent_max;
#endif
uniform float u_roughness_floor;
uniform float u_light_radius;      // metres (sphere/disk/rect), 0 for points
uniform float u_light_tan_half;    // distant: tan of the angular radius
uniform int u_widen;               // shading.light_size_widening

// Cosine factor of a light of angular radius asin(s) on a surface whose normal
// is at cos c from its centre: c above the horizon, the smooth
// (c + s)^2 / (4 s) while the light straddles it, 0 once it has set.
float horizon_cos(float c, float s) {
    if (c >= s) return c;
    if (c <= -s) return 0.0;
    return (c + s) * (c + s) / (4.0 * s);
}

// Microfacet shadowing of a normal-mapped surface's light (Conty Estevez,
// Lecocq and Stein 2019, "A Microfacet-Based Shadowing Function to Solve the
// Bump Terminator Problem"), as the references' normalmap applies it: the
// tilt of the shading normal ns from the smooth normal nv sets a roughness,
// alpha^2 = min(tan^2(tilt) / 8, 1), and the light at angle theta_l from nv
// is shadowed by 2 / (1 + sqrt(1 + alpha^2 tan^2 theta_l)), times the share
// of the light's disk (angular radius asin(sin_a), linear across it) above
// nv's horizon, below which the references' normal map lights nothing.
// 1 without a normal map (ns = nv). rtcompare.gl.maths.normal_map_shadowing
// is the same function.
float terminator(vec3 ns, vec3 nv, vec3 l, float sin_a) {
    // the G-buffer stores the same normal twice where there is no normal map
    if (all(equal(ns, nv))) return 1.0;
    vec3 b = normalize(nv);
    float cp = clamp(dot(normalize(ns), b), -1.0, 1.0);
    float cl = dot(b, l);
    float above = sin_a > 1e-4 ? clamp((cl + sin_a) / (2.0 * sin_a), 0.0, 1.0) : (cl > 0.0 ? 1.0 : 0.0);
    float tan2_p = (1.0 - cp * cp) / max(cp * cp, 1e-12);
    float alpha2 = min(0.125 * tan2_p, 1.0);
    float c2 = max(cl * cl, 1e-12);
    return above * 2.0 / (1.0 + sqrt(1.0 + alpha2 * (1.0 - c2) / c2));
}

#if CONTACT_RAYS > 0 || HORIZON_STEPS > 0
// Both marches get the receiver in view space (pv) and the pixel size per
// unit view depth (pixel) from main(), computed once per fragment.
uniform mat4 u_view_from_world;
uniform float u_contact_length;     // metres marched towards the light
uniform float u_contact_thickness;  // how far behind the depth buffer counts as solid, metres
uniform sampler2D g_back;           // half-size (1 / back depth, 1 / second layer), back_depth.glsl

// How far behind the visible surface at pixel tq (view depth zq) the depth
// buffer counts as solid, for a marched point `behind` metres behind it: to
// that surface's back (a pole is thin, a box deep); u_contact_thickness where
// no back was found; at most u_contact_length (a back found much deeper
// belongs to something else, e.g. a solid whose back faces are wound the
// wrong way); and an alpha-tested sheet (a leaf) is thin whatever lies
// behind it.
float solid_depth(ivec2 tq, float zq, float behind) {
    float ib = texelFetch(g_back, tq / 2, 0).r;
    float zb = ib > 0.0 ? 1.0 / ib : 0.0;
    float d = zb > zq ? min(zb - zq, u_contact_length) : u_contact_thickness;
    if (d > u_contact_thickness && behind > u_contact_thickness && texelFetch(g_vnormal, tq, 0).w > 0.5) d = u_contact_thickness;
    return d;
}
#endif

#if CONTACT_RAYS > 0
uniform vec2 u_contact_taps[CONTACT_RAYS];  // points of the unit disk (maths.vogel_disk)

// Screen-space contact shadow: the share of CONTACT_RAYS rays from p towards
// the light's disk (angular radius asin(sin_a)) that pass behind a visible
// surface (by less than u_contact_thickness) within u_contact_length. It
// sees what the shadow map cannot: an occluder hidden from the light (the
// shadowed side of a box beside the receiver, the far slope of a ridge).
float contact_visibility(vec3 pv, float pixel, vec3 fn, vec3 l, float sin_a, vec2 px) {
    vec3 e1, e2;
    disk_frame(l, e1, e2);
    float tan_a = sin_a * inversesqrt(max(1.0 - sin_a * sin_a, 1e-8));
    float a = 6.28318530718 * ign(px + 17.0);
    float c = cos(a), sn = sin(a);
    float jitter = ign(px.yx + 5.0);
    mat3 rot = mat3(u_view_from_world);
    vec3 nv = rot * fn;
    float plane_k = dot(nv, pv);
    float blocked = 0.0;
    for (int k = 0; k < CONTACT_RAYS; ++k) {
        vec2 o = mat2(c, sn, -sn, c) * u_contact_taps[k];
        vec3 d = normalize(l + tan_a * (o.x * e1 + o.y * e2));
        if (dot(d, fn) <= 0.0) continue;  // below the triangle: facet_visibility()'s part
        vec3 dv = rot * d;
        // start a pixel's width off the surface, along the ray
        vec3 origin = pv + dv * (2.0 * pixel * -pv.z);
        for (int j = 0; j < CONTACT_STEPS; ++j) {
            float t = u_contact_length * (float(j) + jitter) / float(CONTACT_STEPS);
            vec3 q = origin + dv * t;
            vec2 frag;
            if (!view_to_frag(q, frag)) break;
            ivec2 tq = ivec2(frag);
            float zq = texelFetch(g_depth, tq, 0).r;
            if (zq <= 0.0) continue;
            // The receiver's own plane, met along that pixel's view ray, is
            // no occluder (its depth there can differ from the ray point's
            // by much more than a pixel's footprint on a grazed face).
            vec3 ray = view_position(vec2(tq) + 0.5, 1.0);
            float rn = dot(nv, ray);
            if (abs(rn) > 1e-6 && abs(zq - plane_k / rn) < 4.0 * pixel * zq) continue;
            float behind = -q.z - zq;
            // Blocked inside the solid; a pixel's depth step on a grazed
            // surface is no occluder.
            if (behind > 2.0 * pixel * zq && behind < solid_depth(tq, zq, behind)) { blocked += 1.0; break; }
        }
    }
    return 1.0 - blocked / float(CONTACT_RAYS);
}
#endif

#if HORIZON_STEPS > 0
uniform float u_horizon_length;  // metres searched towards the light
uniform float u_horizon_cos;     // the term runs where dot(face normal, light) is below this

// Where the light grazes the receiver its shadow-map texels stretch along the
// light (by 1 / cos of the incidence) and the slope bias grows, so the map
// loses occluders of a few millimetres (a ridge, a groove's edge) that the
// camera's depth buffer still resolves. HORIZON_STEPS samples of the depth
// buffer along the light's direction, out to u_horizon_length, give the
// highest horizon towards the light: the largest angle above the light's
// centre, in the plane of the light and the face normal, at which a sample
// of the surface rises. The visibility is the share of the light's disk
// (angular radius asin(sin_a)) above that horizon (disk_share_above();
// rtcompare.gl.maths.disk_share_above) among its share above the receiver's
// own plane: facet_shadow() takes the part below the plane away already, and
// counting it twice darkened relief's ripples by the facet term again.
// Samples on the receiver's own plane (within a tenth of a pixel's
// footprint: a whole footprint hid the concave kinks between a ripple's
// facets, whose shadows relief's reference shows) and samples the ray passes
// behind (beyond solid_depth()) or well over are no horizon.
float disk_share_above(float d, float a) {
    float x = clamp(d / a, -1.0, 1.0);
    return (acos(x) - x * sqrt(1.0 - x * x)) / PI;
}

const float HORIZON_PLANE_PIXELS = 0.1;
// Samples between the highest one and the one before it: the march's first
// sample on an occluder lies up to a step beyond its edge, whose horizon is
// the highest (a 2 cm ridge under a 10-degree light: mean error behind it
// 0.040 -> 0.027 with 2, 0.026 with 3 or 5; relief 0.9695 -> 0.9690 with 2).
const int HORIZON_REFINE = 2;

// The horizon angle of the depth buffer's surface where the march towards
// the light is t metres out (-1e9: no horizon there).
float horizon_sample(vec3 pv, vec3 dv, vec3 up, vec3 nv, float pixel, float sin_a, float t) {
    vec3 q = pv + dv * t;
    vec2 frag;
    if (!view_to_frag(q, frag)) return -1e9;
    ivec2 tq = ivec2(frag);
    float zq = texelFetch(g_depth, tq, 0).r;
    if (zq <= 0.0) return -1e9;
    vec3 d = view_position(vec2(tq) + 0.5, zq) - pv;
    if (dot(d, nv) < HORIZON_PLANE_PIXELS * pixel * zq) return -1e9;
    float behind = -q.z - zq;
    if (behind > solid_depth(tq, zq, behind)) return -1e9;
    if (behind < -(2.0 * t * sin_a + 2.0 * pixel * zq)) return -1e9;
    return atan(dot(d, up), dot(d, dv));
}

float horizon_visibility(vec3 pv, float pixel, vec3 fn, vec3 l, float sin_a, vec2 px) {
    float jitter = ign(px.yx + 11.0);
    mat3 rot = mat3(u_view_from_world);
    vec3 dv = rot * l;
    vec3 nv = rot * fn;
    vec3 up = nv - dv * dot(nv, dv);  // across the light, towards the normal
    float ul = length(up);
    if (ul < 1e-4) return 1.0;
    up /= ul;
    float alpha = asin(clamp(sin_a, 1e-4, 1.0));
    float best = -1e9;
    float step = u_horizon_length / float(HORIZON_STEPS);
    float start = pixel * -pv.z;  // from a pixel's width off the surface
    float t_best = 0.0;
    for (int j = 0; j < HORIZON_STEPS; ++j) {
        float t = step * (float(j) + jitter) + start;
        float h = horizon_sample(pv, dv, up, nv, pixel, sin_a, t);
        if (h > best) { best = h; t_best = t; }
    }
    if (best > -1e8) {
        for (int k = 1; k <= HORIZON_REFINE; ++k) {
            float t = max(t_best - step * float(k) / float(HORIZON_REFINE + 1), start);
            best = max(best, horizon_sample(pv, dv, up, nv, pixel, sin_a, t));
        }
    }
    // the plane is at -asin(n . l) from the light's centre in this frame
    float plane = -asin(clamp(dot(nv, dv), -1.0, 1.0));
    float above_plane = disk_share_above(plane, alpha);
    if (best <= plane || above_plane < 1e-4) return 1.0;
    return min(disk_share_above(best, alpha) / above_plane, 1.0);
}
#endif

#if TECHNIQUE == SHADOW_RAYTRACED
#include "raytrace.glsl"
#endif

layout(location = 0) out vec4 o_shading;
layout(location = 1) out vec4 o_direct;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(g_depth, px, 0).r;
    if (depth <= 0.0) discard;
    vec3 p = world_position(gl_FragCoord.xy, depth);
    vec4 n_fx = texelFetch(g_normal, px, 0);
    vec3 n = n_fx.xyz;
    vec4 kd_r = texelFetch(g_kd, px, 0);
    vec4 f0_fy = texelFetch(g_f0, px, 0);
    vec3 f0 = f0_fy.rgb;
    vec3 fn = oct_decode(vec2(n_fx.w, f0_fy.w));

    vec3 l;
    vec3 e;  // irradiance on a surface facing the light, W/m^2
#if LIGHT_KIND == LIGHT_DISTANT
    l = -u_light_dir;
    e = u_light_power;
#else
    vec3 lv = u_light_pos - p;
    float d2 = max(dot(lv, lv), 1e-12);
    l = lv * inversesqrt(d2);
    e = u_light_power / d2;
#if LIGHT_KIND == LIGHT_AREA
    e *= max(dot(u_light_dir, -l), 0.0);
#endif
#endif
    vec3 nv = texelFetch(g_vnormal, px, 0).xyz;
#if LIGHT_KIND == LIGHT_DISTANT
    float sin_a = u_light_tan_half / sqrt(1.0 + u_light_tan_half * u_light_tan_half);
#else
    float sin_a = min(u_light_radius * inversesqrt(d2), 1.0);
#endif
    float cos_i = max(dot(n, l), 0.0);
    float cos_v = max(dot(nv, l), 0.0);
    if (sin_a > 1e-4) {
        // part of an area light above the horizon still lights the surface
        cos_i = horizon_cos(dot(n, l), sin_a);
        cos_v = horizon_cos(dot(nv, l), sin_a);
    }
    // No weight (w below) and no light: with the smooth normal turned away
    // even a normal map tilted towards the light gets none (terminator()).
    // Such pixels stay out of the shadow denoiser too.
    if (cos_v <= 0.0 || max(e.r, max(e.g, e.b)) <= 0.0) discard;
    vec3 irr = e * cos_i;

    vec3 v = normalize(u_eye - p);
    vec3 h = normalize(l + v);
    float r = max(kd_r.a, u_roughness_floor);
    float alpha = r * r;
    // A point light's highlight is a dot; an area light's is its reflection.
    // Widening alpha by half the light's angular radius (Karis 2013) gives the
    // normalised lobe about the reflection's size, with the same energy.
#if LIGHT_KIND == LIGHT_DISTANT
    float ang = u_light_tan_half;
#else
    float ang = u_light_radius * inversesqrt(d2);
#endif
    if (u_widen != 0) alpha = min(alpha + 0.5 * ang, 1.0);
#if SHADING_MODEL == SHADING_GGX
    float ndh = max(dot(n, h), 0.0);
    vec3 fres = f0;
#if FRESNEL
    fres = f0 + (1.0 - f0) * pow(1.0 - max(dot(v, h), 0.0), 5.0);
#endif
    // Cook-Torrance with GGX (Trowbridge-Reitz) D and separable Smith G1 (Walter
    // et al. 2007). The renderer never widens alpha for GGX (u_widen = 0).
    float ndl = max(dot(n, l), 1e-4);
    float ndv = max(dot(n, v), 1e-4);
    float a0 = max(r * r, 1e-4);
    float a2 = max(alpha * alpha, 1e-8);
    float dd = ndh * ndh * (a2 - 1.0) + 1.0;
    float D = a2 / (PI * dd * dd);
    float b2 = a0 * a0;
    float G = (2.0 * ndl / (ndl + sqrt(b2 + (1.0 - b2) * ndl * ndl))) * (2.0 * ndv / (ndv + sqrt(b2 + (1.0 - b2) * ndv * ndv)));
    // Burley 2012 diffuse with retro-reflection, as principled has it.
    float fl = pow(1.0 - ndl, 5.0), fv = pow(1.0 - ndv, 5.0);
    float ldh = max(dot(l, h), 0.0);
    float rr = 2.0 * kd_r.a * ldh * ldh;
    float burley = (1.0 - 0.5 * fl) * (1.0 - 0.5 * fv) + rr * (fl + fv + fl * fv * (rr - 1.0));
    vec3 brdf = kd_r.rgb / PI * burley + fres * (D * G / (4.0 * ndl * ndv));
#else
    float expo = clamp(2.0 / (alpha * alpha) - 2.0, u_exponent_min, u_exponent_max);
    float ndh = max(dot(n, h), 0.0);
    vec3 fres = f0;
#if FRESNEL
    // clamp: with the light at the eye v = h, and dot(v, h) can round above 1: pow(< 0, 5) is NaN
    fres = f0 + (1.0 - f0) * pow(1.0 - clamp(dot(v, h), 0.0, 1.0), 5.0);
#endif
    vec3 brdf = kd_r.rgb / PI + fres * ((expo + 8.0) / (8.0 * PI) * pow(ndh, expo));
#endif
    vec3 radiance = brdf * irr * terminator(n, nv, l, sin_a);
    float w = luminance(e) * cos_v;
    bool noisy;
#if CONTACT_RAYS > 0 || HORIZON_STEPS > 0
    vec3 pv = (u_view_from_world * vec4(p, 1.0)).xyz;
    float pixel = 2.0 / (u_proj_scale.y * u_frame_size.y);  // pixel size per unit depth
#endif
#if HORIZON_STEPS > 0
    // Where the light grazes the receiver the map's texels stretch along the
    // light and its slope bias grows: it loses occluders of a few millimetres
    // and gives the ones it keeps umbrae a texel too long (relief's ripples).
    // Where the horizon finds an occluder, the blockers within
    // u_horizon_length are the horizon's, which the depth buffer resolves to
    // a pixel, and the map keeps those beyond. Where it finds none the map
    // keeps them all: a tall occluder right beside the receiver can hide
    // from the horizon's samples (the ray passes deeper inside it than its
    // back faces tell), and the map's umbra is right there. relief
    // (pcss_contact): 0.9626 -> 0.9690 SSIM; leaving the near blockers to the
    // horizon everywhere scored 0.9705 but lit much of a 2 cm ridge's shadow
    // under a 3-degree light (tests/test_contact_shadows.py).
    bool grazed = dot(fn, l) < u_horizon_cos;
    float vh = grazed ? horizon_visibility(pv, pixel, fn, l, sin_a, gl_FragCoord.xy) : 1.0;
    float near = vh < 1.0 ? u_horizon_length : 0.0;
#else
    float near = 0.0;
#endif
#if TECHNIQUE == SHADOW_RAYTRACED
    // exact up to its rays, the receiver's own triangle included (raytrace.glsl)
    float vis = traced_visibility(p, nv, fn, depth, gl_FragCoord.xy);
    float facet = 1.0;
    noisy = vis > 0.0 && vis < 1.0;
#else
    float vis = shadow_visibility(p, fn, l, sin_a, gl_FragCoord.xy, 2.0 * depth / (u_proj_scale.y * u_frame_size.y), near, noisy);
    float facet = facet_shadow(nv, fn, l, sin_a);
#endif
#if CONTACT_RAYS > 0
    // only in PCSS's penumbrae: where its planar-blocker estimate is least sure
    if (vis > 0.0 && vis < 1.0) {
        float vc = contact_visibility(pv, pixel, fn, l, sin_a, gl_FragCoord.xy);
        if (vc < vis) { vis = vc; noisy = true; }
    }
#endif
#if HORIZON_STEPS > 0
    if (vh < vis) { vis = vh; noisy = true; }
#endif
#if SPLIT
    o_shading = vec4(radiance, w);
    // The depth's sign tells the denoiser which values to leave alone; the
    // facet term, exact, waits for light_accumulate.glsl.
    o_direct = vec4(vis, noisy ? depth : -depth, facet, 0.0);
#else
    o_shading = vec4(radiance, w);
    o_direct = vec4(radiance * (vis * facet), w * (vis * facet));
#endif
}
#endif
