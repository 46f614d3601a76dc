// UsdPreviewSurface inputs: each a constant or a texture (bit SLOT_x of
// TEX_FLAGS). The flags are a define, not a uniform: llvmpipe evaluates both
// sides of a branch, so a sampler behind a uniform test costs a texture fetch
// per fragment even when unused; a define compiles it out. Texture rows were flipped on upload, so st (0, 0) is the
// bottom-left texel as USD defines it. Hardware wrap does "repeat"/"clamp";
// "mirror" is applied here per slot (u_wrap[slot]); "black" through a border texel (u_border).

#default TEX_FLAGS 0
uniform ivec2 u_wrap[NUM_SLOTS];
// Texture.st_transform per slot (UsdTransform2d), rows (a, b, c) and (d, e, f): applied before the wrap.
uniform vec3 u_st_s[NUM_SLOTS];
uniform vec3 u_st_t[NUM_SLOTS];
// "black" wrap: the texture has a black border texel on that axis (rtcompare.scene.textures.black_border)
// and the wrapped st maps into its inner texels: (scale_s, offset_s, scale_t, offset_t).
uniform vec4 u_border[NUM_SLOTS];
uniform vec3 u_diffuse;
uniform float u_metallic;
uniform float u_dielectric_f0;  // from the material's ior (rtcompare.gl.maths.dielectric_f0)
uniform float u_roughness;
uniform float u_opacity;
uniform float u_opacity_threshold;
uniform vec3 u_emissive;
uniform vec3 u_specular;
uniform int u_specular_workflow;
uniform sampler2D u_tex_diffuse;
uniform sampler2D u_tex_metallic;
uniform sampler2D u_tex_roughness;
uniform sampler2D u_tex_normal;
uniform sampler2D u_tex_opacity;
uniform sampler2D u_tex_emissive;
uniform sampler2D u_tex_specular;

float wrap1(float x, int mode) {
    if (mode == WRAP_MIRROR) return mirror_wrap(x);
    return x;  // repeat: hardware; clamp and black: clamp-to-edge (black through its border texel)
}

vec4 tex(sampler2D s, vec2 st, int slot) {
    vec3 h = vec3(st, 1.0);
    st = vec2(dot(u_st_s[slot], h), dot(u_st_t[slot], h));
    ivec2 w = u_wrap[slot];
    vec4 b = u_border[slot];
    vec2 uv = vec2(wrap1(st.x, w.x), wrap1(st.y, w.y));
    return texture(s, uv * b.xz + b.yw);
}

bool has_tex(int slot) { return (TEX_FLAGS & (1 << slot)) != 0; }

float opacity_at(vec2 st) {
    return has_tex(SLOT_OPACITY) ? tex(u_tex_opacity, st, SLOT_OPACITY).r : u_opacity;
}

// Alpha test shared by the G-buffer and shadow passes, so cut-outs cast the
// shadows they show.
bool cut_out(vec2 st) {
    return u_opacity_threshold > 0.0 && opacity_at(st) < u_opacity_threshold;
}
