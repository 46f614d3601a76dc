// Pass 5: final linear colour = direct + emission + ambient, where the ambient
// term is the dome's (or a constant) radiance La reflected by a uniform
// environment: La rho AO, rho = kd D + F0 A + B the GGX / Burley lobes
// integrated over the dome at this pixel's N.V and roughness
// (rtcompare.gl.maths.ambient_brdf_table: Fresnel makes a grazing view reflect
// more of the dome, and a rough metal's lobe less than F0).
// MULTIBOUNCE 1 (ao.multibounce): AO brightened by the light that bounces between
// occluders, Jimenez et al. 2016's cubic fit in the albedo rho
// (rtcompare.gl.maths.multibounce_ao; its coefficients are shared constants).
// Pixels without geometry show the dome. Display encoding happens in Python
// through rtcompare.color.to_display, the one transfer both renderers use.
#include "common.glsl"
#include "fullscreen.glsl"

// 0: no material emits (the G-buffer has no emission target).
#default EMISSION 1
// Defines, not uniforms: llvmpipe runs both sides of a branch, so the dome's
// lat-long lookup (atan, asin, a texture fetch) would cost every pixel.
#default DOME_TEXTURE 0
#default HAS_AO 1
#default MULTIBOUNCE 1

#if defined(FRAGMENT_SHADER)
uniform sampler2D g_depth;
uniform sampler2D g_kd;
uniform sampler2D g_f0;
uniform sampler2D g_emission;
uniform sampler2D g_normal;        // (shading normal, -)
uniform sampler2D u_ambient_brdf;  // (A, B, D) over (N.V, roughness), texel centres on 0 and 1
uniform vec3 u_eye;
uniform sampler2D u_direct;
uniform sampler2D u_ao;
uniform sampler2D u_dome;          // lat-long, rows flipped on upload (DOME_TEXTURE 1)
uniform vec3 u_dome_radiance;      // multiplies the texture
uniform mat3 u_light_from_world;   // dome orientation
uniform vec3 u_ambient;            // La, W m^-2 sr^-1
uniform mat4 u_inv_view_proj;
uniform vec2 u_size;

out vec4 o_color;

#if DOME_TEXTURE
vec3 dome(vec3 d) {
    vec3 l = normalize(u_light_from_world * d);
    // Lat-long as Storm and Mitsuba's envmap read it: top row +Y, u = 0 at -Z,
    // u = 0.25 at +X (the texture repeats in u).
    float u = atan(l.x, -l.z) / (2.0 * PI);
    float v = 0.5 + asin(clamp(l.y, -1.0, 1.0)) / PI;
    return u_dome_radiance * texture(u_dome, vec2(u, v)).rgb;
}
#endif

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(g_depth, px, 0).r;
    if (depth <= 0.0) {
#if DOME_TEXTURE
        vec2 ndc = gl_FragCoord.xy / u_size * 2.0 - 1.0;
        vec4 a = u_inv_view_proj * vec4(ndc, -1.0, 1.0);
        vec4 b = u_inv_view_proj * vec4(ndc, 1.0, 1.0);
        o_color = vec4(dome(normalize(b.xyz / b.w - a.xyz / a.w)), 1.0);
#else
        o_color = vec4(u_dome_radiance, 1.0);
#endif
        return;
    }
    vec4 kd_r = texelFetch(g_kd, px, 0);
    vec3 kd = kd_r.rgb;
    vec3 f0 = texelFetch(g_f0, px, 0).rgb;
    vec3 n = texelFetch(g_normal, px, 0).xyz;
    vec3 v = normalize(u_eye - world_position(gl_FragCoord.xy, depth));
    float cells = float(textureSize(u_ambient_brdf, 0).x);
    vec2 st = (vec2(clamp(dot(n, v), 0.0, 1.0), clamp(kd_r.a, 0.0, 1.0)) * (cells - 1.0) + 0.5) / cells;
    vec3 abd = texture(u_ambient_brdf, st).rgb;
#if HAS_AO
    float ao = texelFetch(u_ao, px, 0).r;
#else
    float ao = 1.0;  // AO technique none
#endif
    vec3 c = texelFetch(u_direct, px, 0).rgb;
#if EMISSION
    c += texelFetch(g_emission, px, 0).rgb;
#endif
    vec3 rho = kd * abd.b + f0 * abd.r + abd.g;
#if HAS_AO && MULTIBOUNCE
    vec3 a = MB_A_SLOPE * rho + MB_A_OFFSET, b = MB_B_SLOPE * rho + MB_B_OFFSET, k = MB_C_SLOPE * rho + MB_C_OFFSET;
    vec3 occlusion = max(vec3(ao), ((a * ao + b) * ao + k) * ao);
#else
    vec3 occlusion = vec3(ao);
#endif
    c += u_ambient * rho * occlusion;
    o_color = vec4(c, 1.0);
}
#endif
