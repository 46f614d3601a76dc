// Pass 1: G-buffer. View depth (0 = no geometry, so also the coverage), the
// normal-mapped shading normal, spec/gloss diffuse + roughness, F0, the smooth
// vertex normal, the camera-facing face normal (octahedral, in the spare w of the
// shading normal and F0 targets), and where asked for (rtcompare.gl.passes.gbuffer)
// emission and base colour. The smooth normal's w is 1 on alpha-tested (cut-out)
// materials: sheets with no thickness, for GTAO.
#include "common.glsl"

#default CUTOUT 0
// Output locations of the optional targets, -1 = not drawn (llvmpipe pays for every target).
#default EMISSION_LOCATION -1
#default ALBEDO_LOCATION -1
// 1: a PointInstancer prototype drawn instanced (per-instance model and normal matrices).
#default INSTANCED 0
// 1: the group carries per-vertex colours (Mesh.colors) that multiply the base colour.
#default VERTEX_COLORS 0
// 1 (shading.model "ggx"): kd is the principled BSDF's diffuse albedo, base colour x
// (1 - metallic), not the spec/gloss conversion's base x (1 - F0) x (1 - metallic).
#default PRINCIPLED_DIFFUSE 0

uniform mat4 u_view_proj;
uniform mat4 u_view;
uniform vec3 u_eye;

#if defined(VERTEX_SHADER)
in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;
in vec4 in_tangent;
out vec3 v_pos;
out vec3 v_nrm;
out vec2 v_uv;
out vec4 v_tan;
#if VERTEX_COLORS
in vec3 in_color;
out vec3 v_color;
#endif
#include "instancing.glsl"
void main() {
    v_pos = instance_position(in_position);
    v_nrm = instance_normal(in_normal);
#if INSTANCED
    // A mirroring instance flips the tangent frame's handedness.
    float mirror = determinant(mat3(in_model)) < 0.0 ? -1.0 : 1.0;
    v_tan = vec4(mat3(in_model) * in_tangent.xyz, in_tangent.w * mirror);
#else
    v_tan = in_tangent;
#endif
    v_uv = in_uv;
#if VERTEX_COLORS
    v_color = in_color;
#endif
    gl_Position = u_view_proj * vec4(v_pos, 1.0);
}
#endif

#if defined(FRAGMENT_SHADER)
#include "material.glsl"
in vec3 v_pos;
in vec3 v_nrm;
in vec2 v_uv;
in vec4 v_tan;
#if VERTEX_COLORS
in vec3 v_color;
#endif
layout(location = 0) out float o_depth;
layout(location = 1) out vec4 o_normal;
layout(location = 2) out vec4 o_kd;
layout(location = 3) out vec4 o_f0;
layout(location = 4) out vec4 o_vnormal;
#if EMISSION_LOCATION >= 0
layout(location = EMISSION_LOCATION) out vec4 o_emission;
#endif
#if ALBEDO_LOCATION >= 0
layout(location = ALBEDO_LOCATION) out vec4 o_albedo;
#endif

void main() {
#if CUTOUT
    // Only alpha-tested materials get a discard: a shader that can discard
    // loses early depth testing on llvmpipe.
    if (cut_out(v_uv)) discard;
#endif
    // The triangle's own plane, turned towards the camera: meshes are drawn
    // double-sided (USD scenes disagree on winding), and shading happens on
    // the side that is seen.
    vec3 fn = normalize(cross(dFdx(v_pos), dFdy(v_pos)));
    if (dot(fn, u_eye - v_pos) < 0.0) fn = -fn;
    vec3 n = normalize(v_nrm);
    float side = dot(n, fn) < 0.0 ? -1.0 : 1.0;
    n *= side;
    vec3 ns = n;
    if (has_tex(SLOT_NORMAL)) {
        vec3 t = v_tan.xyz - n * dot(n, v_tan.xyz);
        float tl = length(t);
        if (tl > 1e-6) {
            t /= tl;
            vec3 b = (v_tan.w * side) * cross(n, t);
            vec3 m = tex(u_tex_normal, v_uv, SLOT_NORMAL).xyz;
            ns = normalize(t * m.x + b * m.y + n * m.z);
            // A perturbed normal that faces away from the viewer while the
            // smooth one faces it is mirrored about the smooth normal (its
            // tangential part negated), as the references' normalmap does
            // (Mitsuba's flip_invalid_normals, after Schuessler et al. 2017;
            // rtcompare.gl.maths.flip_invalid_normal).
            vec3 to_eye = u_eye - v_pos;
            if (dot(to_eye, n) * dot(to_eye, ns) <= 0.0) ns = normalize(2.0 * dot(ns, n) * n - ns);
        }
    }
    vec3 base = has_tex(SLOT_DIFFUSE) ? tex(u_tex_diffuse, v_uv, SLOT_DIFFUSE).rgb : u_diffuse;
#if VERTEX_COLORS
    base *= v_color;  // Mesh.colors × the material's diffuse colour (constant or texel)
#endif
    float metallic = clamp(has_tex(SLOT_METALLIC) ? tex(u_tex_metallic, v_uv, SLOT_METALLIC).r : u_metallic, 0.0, 1.0);
    float rough = clamp(has_tex(SLOT_ROUGHNESS) ? tex(u_tex_roughness, v_uv, SLOT_ROUGHNESS).r : u_roughness, 0.0, 1.0);
    vec3 emission = has_tex(SLOT_EMISSIVE) ? tex(u_tex_emissive, v_uv, SLOT_EMISSIVE).rgb : u_emissive;
    vec3 f0;
    vec3 kd;
    if (u_specular_workflow != 0) {
        f0 = has_tex(SLOT_SPECULAR) ? tex(u_tex_specular, v_uv, SLOT_SPECULAR).rgb : u_specular;
#if PRINCIPLED_DIFFUSE
        kd = base;
#else
        kd = base * (1.0 - max(f0.r, max(f0.g, f0.b)));
#endif
        metallic = 0.0;
    } else {
        // glTF metal/rough -> spec/gloss (rtcompare.gl.maths.metal_rough_to_spec_gloss);
        // the diffuse albedo of the spec/gloss model is diffuse * (1 - max(F0)).
        f0 = mix(vec3(u_dielectric_f0), base, metallic);
#if PRINCIPLED_DIFFUSE
        kd = base * (1.0 - metallic);
#else
        vec3 diffuse = base * (1.0 - u_dielectric_f0) * (1.0 - metallic) / max(1.0 - max(f0.r, max(f0.g, f0.b)), SPEC_GLOSS_EPS);
        kd = diffuse * (1.0 - max(f0.r, max(f0.g, f0.b)));
#endif
    }
    float view_depth = -(u_view * vec4(v_pos, 1.0)).z;
    o_depth = view_depth;
    vec2 fn_oct = oct_encode(fn);
    o_normal = vec4(ns, fn_oct.x);
    o_kd = vec4(kd, rough);
    o_f0 = vec4(f0, fn_oct.y);
    o_vnormal = vec4(n, float(CUTOUT));  // alpha-tested: a sheet, no thickness (gtao.glsl)
#if EMISSION_LOCATION >= 0
    o_emission = vec4(emission, 0.0);
#endif
#if ALBEDO_LOCATION >= 0
    o_albedo = vec4(base, 1.0);
#endif
}
#endif
