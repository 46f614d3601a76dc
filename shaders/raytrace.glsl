// Ray-traced shadows (shadows.technique = "raytraced"): shadow rays from the
// G-buffer's surface point through a bounding-volume hierarchy of the scene's
// world-space triangles (rtcompare.gl.bvh, whose docstring has the texel
// layout and whose any_hit() is this traversal in Python), to RT_RAYS points
// of the light spread as the references' emitter sampling spreads them:
//   sphere: uniformly over the cone of directions it subtends;
//   disk / rect (LIGHT_AREA, RT_RECT 0 / 1): uniformly over its area;
//   distant: uniformly over the cone of its angular radius.
// Each ray weighs its unshadowed irradiance (cosine at the smooth normal;
// area lights also the emitter's cosine over the squared distance), so the
// visibility is the references' sum(E shadowed) / sum(E unshadowed). A ray
// below the receiver's own triangle enters the surface and is blocked, as
// the references' is; the facet term is therefore not applied on top.
// Included by lighting.glsl in its fragment stage.

// Set from raytraced.rays by rtcompare/gl/passes/raytrace.py (defines()).
#default RT_RAYS 1
#default RT_RECT 0
// Alpha-tested materials the hierarchy holds (cut-out slots), 0 = none.
#default RT_CUT_SLOTS 0

uniform sampler2D u_bvh_nodes;
uniform sampler2D u_bvh_tris;
uniform vec2 u_rt_taps[RT_RAYS];   // points of the unit square (maths.sobol_2d), rotated per pixel
uniform float u_rt_offset;         // ray start off the surface per metre of view depth (raytraced.offset)
uniform float u_rt_far;            // a distant light's rays end this far away, metres
#if RT_RECT
uniform vec3 u_light_u;            // rect: full width and height vectors, metres
uniform vec3 u_light_v;
#endif

vec4 bvh_texel(sampler2D s, int i) {
    return texelFetch(s, ivec2(i % BVH_WIDTH, i / BVH_WIDTH), 0);
}

#if RT_CUT_SLOTS > 0
// Cut-outs: every slot's binary mask (opacity >= threshold, the references'
// nearest-filtered mask, black-border padded as rtcompare.scene.textures
// does) in one atlas, at u_cut_rect = (x, y, width, height) texels.
uniform sampler2D u_bvh_uvs;
uniform sampler2D u_cut_atlas;
uniform vec4 u_cut_rect[RT_CUT_SLOTS];
uniform ivec2 u_cut_wrap[RT_CUT_SLOTS];
uniform vec3 u_cut_st_s[RT_CUT_SLOTS];
uniform vec3 u_cut_st_t[RT_CUT_SLOTS];
uniform vec4 u_cut_border[RT_CUT_SLOTS];

float cut_wrap(float x, int mode) {
    if (mode == WRAP_REPEAT) return fract(x);
    if (mode == WRAP_MIRROR) return mirror_wrap(x);
    return clamp(x, 0.0, 1.0);
}

// Whether triangle j (of cut-out slot `slot`) is solid at barycentrics (b1, b2).
bool cut_solid(int j, int slot, float b1, float b2) {
    vec4 a = bvh_texel(u_bvh_uvs, BVH_UV_TEXELS * j);
    vec2 uv2 = bvh_texel(u_bvh_uvs, BVH_UV_TEXELS * j + 1).xy;
    vec3 st = vec3(a.xy * (1.0 - b1 - b2) + a.zw * b1 + uv2 * b2, 1.0);
    vec2 s = vec2(dot(u_cut_st_s[slot], st), dot(u_cut_st_t[slot], st));
    ivec2 w = u_cut_wrap[slot];
    vec4 b = u_cut_border[slot];
    vec2 uv = vec2(cut_wrap(s.x, w.x), cut_wrap(s.y, w.y)) * b.xz + b.yw;
    vec4 r = u_cut_rect[slot];
    ivec2 t = ivec2(min(floor(uv * r.zw), r.zw - 1.0) + r.xy);
    return texelFetch(u_cut_atlas, t, 0).r > 0.5;
}
#endif

// Möller-Trumbore, both sides: whether triangle j meets the ray within (0, tmax).
bool hit_triangle(int j, vec3 o, vec3 d, float tmax) {
    vec4 t0 = bvh_texel(u_bvh_tris, BVH_TRI_TEXELS * j);
    vec3 e1 = bvh_texel(u_bvh_tris, BVH_TRI_TEXELS * j + 1).xyz;
    vec3 e2 = bvh_texel(u_bvh_tris, BVH_TRI_TEXELS * j + 2).xyz;
    vec3 pv = cross(d, e2);
    float det = dot(e1, pv);
    if (abs(det) < 1e-20) return false;
    float inv = 1.0 / det;
    vec3 tv = o - t0.xyz;
    float b1 = dot(tv, pv) * inv;
    if (b1 < 0.0 || b1 > 1.0) return false;
    vec3 qv = cross(tv, e1);
    float b2 = dot(d, qv) * inv;
    if (b2 < 0.0 || b1 + b2 > 1.0) return false;
    float t = dot(e2, qv) * inv;
    if (t <= 0.0 || t >= tmax) return false;
#if RT_CUT_SLOTS > 0
    if (t0.w >= 0.0 && !cut_solid(j, int(t0.w), b1, b2)) return false;
#endif
    return true;
}

// Whether anything lies on the ray o + t d, 0 < t < tmax (d unit).
bool occluded(vec3 o, vec3 d, float tmax) {
    vec3 inv = 1.0 / d;
    int stack[BVH_STACK];
    int sp = 0;
    int k = 0;
    while (true) {
        vec4 a = bvh_texel(u_bvh_nodes, BVH_NODE_TEXELS * k);
        vec4 b = bvh_texel(u_bvh_nodes, BVH_NODE_TEXELS * k + 1);
        vec3 ta = (a.xyz - o) * inv, tb = (b.xyz - o) * inv;
        vec3 tn = min(ta, tb), tf = max(ta, tb);
        float near = max(max(tn.x, tn.y), max(tn.z, 0.0));
        float far = min(min(tf.x, tf.y), min(tf.z, tmax));
        if (near <= far) {
            int count = int(b.w);
            if (count < 0) {
                // the child nearer the origin along the split axis first: an
                // occluder near the receiver ends the search sooner
                int right = int(a.w);
                if (d[-count - 1] >= 0.0) { stack[sp++] = right; k += 1; }
                else { stack[sp++] = k + 1; k = right; }
                continue;
            }
            int first = int(a.w);
            for (int j = first; j < first + count; ++j)
                if (hit_triangle(j, o, d, tmax)) return true;
        }
        if (sp == 0) break;
        k = stack[--sp];
    }
    return false;
}

// A direction in the cone of half-angle acos(cos_max) about axis w,
// uniformly in solid angle, from a point (u, v) of the unit square.
vec3 cone_direction(vec3 w, float cos_max, vec2 uv) {
    float c = 1.0 - uv.x * (1.0 - cos_max);
    float s = sqrt(max(1.0 - c * c, 0.0));
    float phi = 2.0 * PI * uv.y;
    vec3 e1, e2;
    disk_frame(w, e1, e2);
    return normalize(w * c + s * (cos(phi) * e1 + sin(phi) * e2));
}

// Shirley-Chiu concentric map of the unit square onto the unit disk.
vec2 concentric_disk(vec2 uv) {
    vec2 q = 2.0 * uv - 1.0;
    if (q.x == 0.0 && q.y == 0.0) return vec2(0.0);
    float r, phi;
    if (abs(q.x) > abs(q.y)) { r = q.x; phi = 0.25 * PI * q.y / q.x; }
    else { r = q.y; phi = 0.5 * PI - 0.25 * PI * q.x / q.y; }
    return r * vec2(cos(phi), sin(phi));
}

// The light's visibility from surface point p (smooth normal nv, face normal
// fn turned to the camera) at view depth `depth` metres.
float traced_visibility(vec3 p, vec3 nv, vec3 fn, float depth, vec2 px) {
    // Off the surface by what the depth buffer's reconstruction can be off
    // by: lifting the origin shortens every shadow, by offset / tan(elevation)
    // under a grazing light.
    vec3 o = p + fn * (u_rt_offset * depth);
    vec2 rot = vec2(ign(px), ign(px.yx + 7.0));
#if LIGHT_KIND == LIGHT_SPHERE || LIGHT_KIND == LIGHT_DISTANT
#if LIGHT_KIND == LIGHT_SPHERE
    vec3 lc = u_light_pos - o;
    float dc2 = dot(lc, lc);
    vec3 w = lc * inversesqrt(dc2);
    float r2 = u_light_radius * u_light_radius;
    float cos_max = r2 < dc2 ? sqrt(1.0 - r2 / dc2) : -1.0;
    int rays = u_light_radius > 0.0 ? RT_RAYS : 1;
#else
    vec3 w = -u_light_dir;
    float cos_max = inversesqrt(1.0 + u_light_tan_half * u_light_tan_half);
    int rays = u_light_tan_half > 0.0 ? RT_RAYS : 1;
#endif
#else
    int rays = RT_RAYS;
    vec3 e1, e2;
    disk_frame(u_light_dir, e1, e2);
#endif
    float lit = 0.0, total = 0.0;
    for (int k = 0; k < rays; ++k) {
        vec2 uv = fract(u_rt_taps[k] + rot);
        vec3 d;
        float tmax, wt;
#if LIGHT_KIND == LIGHT_SPHERE
        if (rays == 1) { d = w; tmax = sqrt(dc2) - u_light_radius; }
        else {
            d = cone_direction(w, cos_max, uv);
            // the nearer of the ray's meetings with the light's sphere
            float bq = dot(d, lc);
            tmax = bq - sqrt(max(bq * bq - (dc2 - r2), 0.0));
        }
        wt = max(dot(nv, d), 0.0);
#elif LIGHT_KIND == LIGHT_DISTANT
        d = rays == 1 ? w : cone_direction(w, cos_max, uv);
        tmax = u_rt_far;
        wt = max(dot(nv, d), 0.0);
#else
#if RT_RECT
        vec3 q = u_light_pos + (uv.x - 0.5) * u_light_u + (uv.y - 0.5) * u_light_v;
#else
        vec2 c = concentric_disk(uv) * u_light_radius;
        vec3 q = u_light_pos + c.x * e1 + c.y * e2;
#endif
        vec3 lq = q - o;
        float dq2 = max(dot(lq, lq), 1e-12);
        tmax = sqrt(dq2);
        d = lq / tmax;
        wt = max(dot(nv, d), 0.0) * max(dot(u_light_dir, -d), 0.0) / dq2;
#endif
        if (wt <= 0.0) continue;
        total += wt;
        // below the receiver's own plane the ray enters the surface
        if (dot(d, fn) > 0.0 && !occluded(o, d, tmax * (1.0 - 1e-5))) lit += wt;
    }
    return total > 0.0 ? lit / total : 1.0;
}
