// Shadow-map lookups and the four shadow techniques.
//
// Maps store float distances (see shadow_depth.glsl). A tap is an offset in
// the map's tangent plane: tangent units (tan of the angle off the receiver's
// ray) for cube/perspective maps, metres for orthographic maps. Each tap is
// compared with the *receiver plane's* depth along that tap's ray, so that
// wide PCF/PCSS kernels on tilted receivers do not self-shadow; the remaining
// constant + slope-scaled bias is in shadow-map texels at the receiver.
//
// The PCSS blocker search instead tests each texel's stored point by its
// height above the receiver's plane (search_quad()), the same bias turned
// into metres along the normal.
//
// Cube maps are six faces in one 3x2 atlas (face f at tile (f % 3, f / 3)).
// A kernel that cannot leave its receiver's face maps its taps to that face
// directly (tap_face()); otherwise every tap selects its own face, so kernels
// cross face edges seamlessly.

#default MAP_KIND MAP_CUBE
#default TECHNIQUE SHADOW_PCSS
#default BLOCKER_TAPS 16
#default FILTER_TAPS 32
// 0: every cube tap chooses its face (the general path tap_face() must agree with)
#default FACE_TAPS 1
// 1: the blocker search gathers 2x2 texels per tap (cube and ortho maps)
#default BLOCKER_GATHER 1
// strips of facet_visibility()'s light-disk integral; 0: no facet term
#default FACET_STRIPS 4
// PCSS filter taps landing on a blocker whose cone is under this share of
// the kernel's radius are taken again where the ray passes it (filter_tap()).
// 0.7: pcss_contact on contact_shadows 0.9730 -> 0.9769 SSIM, box_on_plane
// 0.9844 -> 0.9860 (0.5 and 0.85 within 0.0001 of it, 0.95 0.0002 lower).
#default REPROJECT_BELOW 0.7

uniform sampler2D u_shadow_map;
uniform int u_map_res;
uniform vec3 u_face_fwd[6];
uniform vec3 u_face_right[6];
uniform vec3 u_face_up[6];
uniform mat4 u_shadow_view_proj;
uniform mat4 u_shadow_inv_view_proj; // perspective maps: texel centre -> world
uniform vec3 u_map_origin;     // light centre (cube/perspective) or ortho eye
uniform vec3 u_map_dir;        // ortho: light travel direction
uniform vec3 u_map_right;      // ortho: map +x, metres
uniform vec3 u_map_up;         // ortho: map +y, metres
uniform float u_map_extent;    // ortho: side of the map, metres
uniform float u_texel;         // tangent units (cube/perspective) or metres (ortho) per texel
uniform float u_depth_bias;    // texels
uniform float u_slope_bias;    // texels x tan(theta)
uniform float u_max_slope;     // cap on that tan(theta) (shadows.max_slope)
uniform float u_normal_offset; // texels
uniform float u_light_size;    // PCSS: light radius, metres (cube/perspective) or tan(half angle) (ortho)
uniform float u_search_near;   // PCSS: nearest geometry to the light, metres
uniform float u_radius_min;    // PCSS filter radius bounds, texels
uniform float u_radius_max;
uniform float u_pcf_radius;    // PCF radius, texels
uniform float u_denoise_min_radius; // kernels up to this radius (texels) that agree are exact
uniform float u_denoise_sharp_pixels; // PCSS penumbrae up to this wide (pixels) are exact
uniform vec2 u_blocker_taps[BLOCKER_TAPS];
uniform vec2 u_filter_taps[FILTER_TAPS];

const float NO_BLOCKER = 1e30;

ivec2 texel_of(vec2 uv) {
    return clamp(ivec2(floor(uv * float(u_map_res))), ivec2(0), ivec2(u_map_res - 1));
}

// Stored distance in the texel a direction (from the light) falls in, and
// (out) the direction of that texel's centre: the stored distance is exact
// along that ray, so comparing it with the receiver plane's depth along the
// same ray needs no bias for the texel's footprint (see tap()).
#if MAP_KIND == MAP_CUBE
// The face a direction from the light falls in: its major axis and sign.
int cube_face(vec3 d) {
    vec3 a = abs(d);
    int axis = (a.x >= a.y && a.x >= a.z) ? 0 : (a.y >= a.z ? 1 : 2);
    float c = axis == 0 ? d.x : (axis == 1 ? d.y : d.z);
    return 2 * axis + (c < 0.0 ? 1 : 0);
}
#endif

float fetch_dir(vec3 d, out vec3 centre) {
#if MAP_KIND == MAP_CUBE
    int face = cube_face(d);
    float c = dot(d, u_face_fwd[face]);
    vec2 uv = vec2(dot(d, u_face_right[face]), dot(d, u_face_up[face])) / c * 0.5 + 0.5;
    ivec2 t = texel_of(uv);
    vec2 uc = (vec2(t) + 0.5) / float(u_map_res) * 2.0 - 1.0;
    centre = u_face_fwd[face] + uc.x * u_face_right[face] + uc.y * u_face_up[face];
    return texelFetch(u_shadow_map, t + ivec2(face % 3, face / 3) * u_map_res, 0).r;
#else
    centre = d;
    vec4 clip = u_shadow_view_proj * vec4(u_map_origin + d, 1.0);
    if (clip.w <= 0.0) return NO_BLOCKER;
    vec2 uv = clip.xy / clip.w * 0.5 + 0.5;
    if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) return NO_BLOCKER;
    ivec2 t = texel_of(uv);
    vec2 ndc = (vec2(t) + 0.5) / float(u_map_res) * 2.0 - 1.0;
    vec4 w = u_shadow_inv_view_proj * vec4(ndc, 0.0, 1.0);
    centre = w.xyz / w.w - u_map_origin;
    return texelFetch(u_shadow_map, t, 0).r;
#endif
}

struct Receiver {
    vec3 p;       // offset receiver position
    vec3 n;       // face normal
    vec3 dir;     // cube/persp: unit ray light -> receiver; ortho: light direction
    vec3 t;       // tangent-plane basis (unit)
    vec3 b;
    float dist;   // cube/persp: distance from the light; ortho: depth along dir
    vec2 xy;      // ortho: map coordinates, metres
    float tan_theta; // of the light's incidence on the receiver
    float texel;  // metres per texel at the receiver
    float k;      // cube/persp: dot(n, p - light), the receiver plane's offset from the light
    float beta;   // the bias as a height above the receiver's plane, metres (blocker search)
    float near;   // blockers nearer the receiver than this along the ray (metres) are left out: the screen-space horizon's (0: none)
#if MAP_KIND == MAP_CUBE
    // The receiver ray's face, and the ray, the tangent basis and the normal
    // in that face's (right, up, forward) frame: a kernel that stays in the
    // face maps each tap to the face linearly (tap_face()), without choosing
    // a face per tap.
    int face;
    ivec2 tile;   // the face's texel origin in the atlas
    vec3 fa, ft, fb, fn;
    float margin; // forward minus the largest side component of dir, tangent units
#endif
};

Receiver make_receiver(vec3 p, vec3 n, vec3 to_light, float near) {
    Receiver r;
    float c = clamp(dot(n, to_light), 1e-3, 1.0);
    float tan_theta = min(sqrt(1.0 - c * c) / c, 10.0);
#if MAP_KIND == MAP_ORTHO
    r.texel = u_texel;
    r.p = p + n * (u_normal_offset * r.texel);
    r.dir = u_map_dir;
    r.t = u_map_right;
    r.b = u_map_up;
    vec3 q = r.p - u_map_origin;
    r.dist = dot(q, r.dir);
    r.xy = vec2(dot(q, r.t), dot(q, r.b));
    r.k = 0.0;
#else
    float d0 = length(p - u_map_origin);
    r.texel = u_texel * d0;
    r.p = p + n * (u_normal_offset * r.texel);
    vec3 v = r.p - u_map_origin;
    r.dist = length(v);
    r.dir = v / r.dist;
    basis(r.dir, r.t, r.b);
    r.xy = vec2(0.0);
    r.k = dot(n, r.p - u_map_origin);
#if MAP_KIND == MAP_CUBE
    r.face = cube_face(r.dir);
    r.tile = ivec2(r.face % 3, r.face / 3) * u_map_res;
    mat3 f = transpose(mat3(u_face_right[r.face], u_face_up[r.face], u_face_fwd[r.face]));
    r.fa = f * r.dir;
    r.ft = f * r.t;
    r.fb = f * r.b;
    r.fn = f * n;
    r.margin = r.fa.z - max(abs(r.fa.x), abs(r.fa.y));
#endif
#endif
    r.n = n;
    r.tan_theta = tan_theta;
    // the along-the-ray bias of tap(), texel (depth + slope tan), times cos
    r.beta = r.texel * (u_depth_bias * c + u_slope_bias * sqrt(1.0 - c * c));
    r.near = near;
    return r;
}

// One tap: x = the receiver plane's depth along the ray through the centre
// of the texel the tap falls in, minus the bias; y = the distance stored in
// that texel. Both are depths along the same ray, so on a planar receiver
// they agree to rounding at any incidence: the bias covers rounding, curved
// receivers and concave creases (where the plane, carried to a neighbouring
// texel's centre, passes behind the adjoining face), not the texel's
// footprint, which is what the old comparison along the tap's own ray needed
// it for.
// Cube/perspective taps: the receiver plane's depth along the texel centre's
// unit ray, whose cosine with the normal is nd, less the bias; and stored.
vec2 plane_tap(Receiver r, float nd, float stored) {
    float t = r.dist;
    // A ray that never meets the receiver's plane compares with the
    // receiver's own distance; one that meets it far away is capped.
    if (nd < -0.02) t = min(r.k / nd, 4.0 * r.dist);
    float c = max(-nd, 0.02);
    float tan_theta = min(sqrt(max(1.0 - c * c, 0.0)) / c, u_max_slope);
    float bias = u_texel * t * (u_depth_bias + u_slope_bias * tan_theta);
    // A ray that meets the receiver's plane from behind (the part of the
    // light it comes from is below the receiver's horizon): what it meets
    // before the plane lies behind it, and nothing behind the plane can hide
    // the part of the light above the horizon (a blocker lies on a segment
    // from the receiver to that part, wholly in front of the plane). Without
    // this, a face that an area light grazes, or a sphere near its
    // terminator, is shadowed by its own solid.
    if (nd > 0.02 && stored * nd - r.k < u_texel * r.dist * u_depth_bias) stored = NO_BLOCKER;
    return vec2(t - bias - r.near, stored);
}

#if MAP_KIND == MAP_CUBE
// Whether every tap of a kernel of radius R (tangent units) about the
// receiver's ray falls in the ray's own face. Side s of the face is where
// dot(g_s, x) = x.z -+ x.x (or x.y) = 0, |g_s| = sqrt(2); over the disk of
// offsets o (perpendicular to the unit ray a, |o| <= R) the least value of
// dot(g_s, a + o) is m - R sqrt(2 - m^2), m = dot(g_s, a), which grows with
// m: the nearest side (margin) decides.
bool in_face(Receiver r, float R) {
    float m = r.margin;
    return m > 0.0 && m * m > R * R * (2.0 - m * m);
}

// tap() for a tap known to fall in the receiver ray's face (in_face()): the
// same texel and the same comparison as fetch_dir(), computed in the face's
// frame, where the tap's direction is linear in o.
vec2 tap_face(Receiver r, vec2 o) {
    vec3 x = r.fa + o.x * r.ft + o.y * r.fb;
    ivec2 t = texel_of(x.xy / x.z * 0.5 + 0.5);
    vec2 uc = (vec2(t) + 0.5) / float(u_map_res) * 2.0 - 1.0;
    float stored = texelFetch(u_shadow_map, t + r.tile, 0).r;
    // the texel centre's ray is (uc, 1) in the face's frame
    float nd = (dot(r.fn.xy, uc) + r.fn.z) * inversesqrt(dot(uc, uc) + 1.0);
    return plane_tap(r, nd, stored);
}
#endif

// One tap: x = the receiver plane's depth along the ray through the centre
// of the texel the tap falls in, minus the bias; y = the distance stored in
// that texel. Both are depths along the same ray, so on a planar receiver
// they agree to rounding at any incidence: the bias covers rounding, curved
// receivers and concave creases (where the plane, carried to a neighbouring
// texel's centre, passes behind the adjoining face), not the texel's
// footprint, which is what the old comparison along the tap's own ray needed
// it for. fast: the tap is in the receiver ray's cube face (in_face()).
vec2 tap(Receiver r, vec2 o, bool fast) {
#if MAP_KIND == MAP_ORTHO
    vec2 xy = r.xy + o;
    vec2 uv = xy / u_map_extent + 0.5;
    if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) return vec2(0.0, NO_BLOCKER);
    ivec2 t = texel_of(uv);
    vec2 oc = ((vec2(t) + 0.5) / float(u_map_res) - 0.5) * u_map_extent - r.xy;
    vec3 off = oc.x * r.t + oc.y * r.b;
    float nd = dot(r.n, r.dir);
    float dz = abs(nd) > 1e-2 ? -dot(r.n, off) / nd : 0.0;
    float stored = texelFetch(u_shadow_map, t, 0).r;
    float bias = r.texel * (u_depth_bias + u_slope_bias * r.tan_theta);
    // The light's centre below the horizon (see plane_tap()): only what lies
    // in front of the plane can hide the part of the light above it.
    if (nd > 1e-2) {
        if (stored < r.dist + dz + r.texel * u_depth_bias) stored = NO_BLOCKER;
        return vec2(r.dist - bias - r.near, stored);
    }
    return vec2(r.dist + dz - bias - r.near, stored);
#else
#if MAP_KIND == MAP_CUBE
    if (fast) return tap_face(r, o);
#endif
    vec3 dc;
    float stored = fetch_dir(r.dir + o.x * r.t + o.y * r.b, dc);
    return plane_tap(r, dot(r.n, normalize(dc)), stored);
#endif
}

// Whether the fast per-face taps serve a kernel of radius R (tangent units).
bool fast_kernel(Receiver r, float R) {
#if MAP_KIND == MAP_CUBE && FACE_TAPS
    return in_face(r, R);
#else
    return false;
#endif
}

// Radius of the cone from the receiver to the light's disk where it passes
// distance (ortho: depth) s from the light, in map units: r (1/s - 1/d_r) in
// tangent units, tan(half angle) (d_r - s) metres for ortho maps. A closer
// surface is a blocker only inside it.
float cone_radius(Receiver r, float s) {
#if MAP_KIND == MAP_ORTHO
    return u_light_size * (r.dist - s);
#else
    return u_light_size * (1.0 / max(s, 1e-4) - 1.0 / r.dist);
#endif
}

// cone_radius(), at least the filter's smallest radius.
float filter_cone(Receiver r, float s) {
    return max(cone_radius(r, s), u_radius_min * u_texel);
}

#if BLOCKER_GATHER && MAP_KIND != MAP_PERSPECTIVE
// The blocker search reads 2x2 texels per tap (textureGather, one fetch's
// cost on llvmpipe), in textureGather's order (i0, j1), (i1, j1), (i1, j0),
// (i0, j0); perspective maps read one texel per tap.
#define GATHER 4
const vec4 GATHER_DX = vec4(0.0, 1.0, 1.0, 0.0);
const vec4 GATHER_DY = vec4(1.0, 1.0, 0.0, 0.0);

// Blockers among four gathered texels: s = their stored distances (ortho:
// depths), h = the height of each stored point above the receiver's plane
// (n . (b - p), metres), rho = the tap's offset (tangent units / metres).
// A blocker lies in front of the plane by more than the bias (the receiver's
// own surface, and anything behind its plane, cannot hide the light above
// its horizon), nearer the light than the receiver (by more than r.near), and inside the cone from
// the receiver to the light's disk, as in tap()'s search. Returns
// (the largest blocker distance, 0 if none; the blocker count).
vec2 quad_blockers(Receiver r, vec4 s, vec4 h, float rho) {
    vec4 front = vec4(greaterThan(h, vec4(r.beta)));
    vec4 nearer = vec4(lessThan(s, vec4(r.dist - r.near)));
    // filter_cone(), four at a time
#if MAP_KIND == MAP_ORTHO
    vec4 radius = max(u_light_size * (r.dist - s), vec4(u_radius_min * u_texel));
#else
    vec4 radius = max(u_light_size * (1.0 / max(s, vec4(1e-4)) - 1.0 / r.dist), vec4(u_radius_min * u_texel));
#endif
    vec4 m = front * nearer * vec4(lessThanEqual(vec4(rho), radius));
    vec4 ms = m * s;
    return vec2(max(max(ms.x, ms.y), max(ms.z, ms.w)), dot(m, vec4(1.0)));
}

#if MAP_KIND == MAP_CUBE
// The quad of face `face` (atlas tile origin `tile`, receiver normal fnf in
// the face's frame) around face uv in [0, 1]^2, kept inside the face.
vec2 face_quad(Receiver r, ivec2 tile, vec3 fnf, vec2 uv, float rho) {
    float res = float(u_map_res);
    ivec2 i0 = clamp(ivec2(floor(uv * res - 0.5)), ivec2(0), ivec2(u_map_res - 2));
    vec4 s = textureGather(u_shadow_map, (vec2(i0 + tile) + 1.0) / vec2(3 * u_map_res, 2 * u_map_res), 0);
    // texel centres in the face's [-1, 1]^2; a stored point is light + s (ux, uy, 1) / |(ux, uy, 1)|
    vec4 ux = (float(i0.x) + 0.5 + GATHER_DX) / res * 2.0 - 1.0;
    vec4 uy = (float(i0.y) + 0.5 + GATHER_DY) / res * 2.0 - 1.0;
    vec4 h = s * (fnf.x * ux + fnf.y * uy + fnf.z) * inversesqrt(ux * ux + uy * uy + 1.0) - r.k;
    return quad_blockers(r, s, h, rho);
}
#endif

// The blocker search's gathered quad at tap offset o; fast as in tap().
vec2 search_quad(Receiver r, vec2 o, bool fast, vec3 nt) {
    float rho = length(o);
#if MAP_KIND == MAP_ORTHO
    vec2 xy = r.xy + o;
    vec2 uv = xy / u_map_extent + 0.5;
    if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) return vec2(0.0);
    float res = float(u_map_res);
    ivec2 i0 = clamp(ivec2(floor(uv * res - 0.5)), ivec2(0), ivec2(u_map_res - 2));
    vec4 s = textureGather(u_shadow_map, (vec2(i0) + 1.0) / res, 0);
    // texel centres relative to the receiver in the map plane, metres; nt =
    // the normal's (right, up, direction) components
    float e = u_map_extent / res;
    vec2 c0 = ((vec2(i0) + 0.5) / res - 0.5) * u_map_extent - r.xy;
    vec4 h = (c0.x + e * GATHER_DX) * nt.x + (c0.y + e * GATHER_DY) * nt.y + (s - r.dist) * nt.z;
    return quad_blockers(r, s, h, rho);
#else
    if (fast) {
        vec3 x = r.fa + o.x * r.ft + o.y * r.fb;
        return face_quad(r, r.tile, r.fn, x.xy / x.z * 0.5 + 0.5, rho);
    }
    vec3 d = r.dir + o.x * r.t + o.y * r.b;
    int face = cube_face(d);
    vec3 R = u_face_right[face], U = u_face_up[face], F = u_face_fwd[face];
    vec2 uv = vec2(dot(d, R), dot(d, U)) / dot(d, F) * 0.5 + 0.5;
    return face_quad(r, ivec2(face % 3, face / 3) * u_map_res, vec3(dot(r.n, R), dot(r.n, U), dot(r.n, F)), uv, rho);
#endif
}
#else
#define GATHER 1
#endif

// PCSS blocker search over the kernel u_blocker_taps rotated by rot and
// scaled to search (tangent units / metres): (the largest stored distance
// of a blocker, 0 if none; the blocker count). fast as in tap(), the same
// for every tap.
vec2 blockers(Receiver r, mat2 rot, float search, bool fast) {
    vec2 acc = vec2(0.0);
#if GATHER == 4
    vec3 nt = vec3(dot(r.n, r.t), dot(r.n, r.b), dot(r.n, r.dir));
    for (int i = 0; i < BLOCKER_TAPS; ++i) {
        vec2 q = search_quad(r, rot * u_blocker_taps[i] * search, fast, nt);
        acc = vec2(max(acc.x, q.x), acc.y + q.y);
    }
#else
    for (int i = 0; i < BLOCKER_TAPS; ++i) {
        vec2 o = rot * u_blocker_taps[i] * search;
        vec2 z = tap(r, o, fast);
        if (z.y < z.x && length(o) <= filter_cone(r, z.y)) acc = vec2(max(acc.x, z.y), acc.y + 1.0);
    }
#endif
    return acc;
}

// One tap of the PCF / PCSS filter at offset o: 1 lit, 0 blocked. fast as
// in tap(). reproject (PCSS; a constant at each call site, so no branch is
// left of it): the kernel of radius `radius`, the cone of the blocker
// nearest the receiver, maps the light's disk onto the map where the rays
// from the receiver to it pass that blocker's depth, so tap o tests the ray
// to the light's point o / radius there. A blocker still nearer the
// receiver in that texel (one the sparse search missed, its cone under
// REPROJECT_BELOW of the radius) is not where that ray passes it: the ray
// passes its depth at o * cone / radius, which is tapped instead (o shrinks:
// a fast kernel stays in its face).
float filter_tap(Receiver r, vec2 o, float radius, bool fast, bool reproject) {
    vec2 z = tap(r, o, fast);
    if (reproject) {
        // One branch, not one inside another: nested, llvmpipe's lighting
        // pass took 5 ms longer (bench, 512²) for the same taps.
        float cone = z.y < z.x ? filter_cone(r, z.y) : radius;
        if (cone < REPROJECT_BELOW * radius) z = tap(r, o * (cone / radius), fast);
    }
    return z.y >= z.x ? 1.0 : 0.0;
}

// The filter (filter_tap()) over the kernel u_filter_taps of radius `radius`
// rotated by angle: PCF, or PCSS's with reproject.
float pcf(Receiver r, float radius, float angle, bool reproject) {
    float c = cos(angle), s = sin(angle);
    mat2 rot = mat2(c, s, -s, c);
    float lit = 0.0;
    // One loop or the other, not a branch per tap: llvmpipe runs both sides
    // of a branch its lanes disagree on, and a per-tap branch costs more
    // than the face selection it saves.
    if (fast_kernel(r, radius)) {
        for (int i = 0; i < FILTER_TAPS; ++i) lit += filter_tap(r, rot * u_filter_taps[i] * radius, radius, true, reproject);
    } else {
        for (int i = 0; i < FILTER_TAPS; ++i) lit += filter_tap(r, rot * u_filter_taps[i] * radius, radius, false, reproject);
    }
    return lit / float(FILTER_TAPS);
}

// Share of the light's irradiance (weighted by the smooth normal ns) that
// arrives from above the receiver's own triangle plane (face normal n): a
// shadow ray below that plane enters the surface, so where the interpolated
// normal sees more of the light than the flat triangle does (the terminator
// of a tessellated curved surface) the triangle shadows its own pixel, as it
// does in the references' ray casts. No shadow map can show this: a receiver
// never occludes itself there. Both cosines are linear across the light's
// disk (angular radius asin(sin_a)); FACET_STRIPS strips of it, each
// integrated in closed form up to the triangle's horizon
// (rtcompare.gl.maths.facet_visibility is the same sum).
#if FACET_STRIPS > 0
// integral of max(0, alpha + beta v) over [v1, v2]
float positive_linear(float alpha, float beta, float v1, float v2) {
    if (beta == 0.0) return max(alpha, 0.0) * (v2 - v1);
    float v0 = -alpha / beta;
    float lo = beta > 0.0 ? max(v1, v0) : v1;
    float hi = beta < 0.0 ? min(v2, v0) : v2;
    return hi > lo ? alpha * (hi - lo) + 0.5 * beta * (hi * hi - lo * lo) : 0.0;
}

float facet_visibility(vec3 ns, vec3 n, vec3 l, float sin_a) {
    float cg = dot(n, l);
    if (cg >= sin_a) return 1.0;
    if (cg <= -sin_a) return 0.0;
    float cs = dot(ns, l);
    vec3 e1, e2;
    disk_frame(l, e1, e2);
    float tan_a = sin_a * inversesqrt(max(1.0 - sin_a * sin_a, 1e-8));
    vec2 g = tan_a * vec2(dot(n, e1), dot(n, e2));
    float glen = max(length(g), 1e-12);
    vec2 f = g / glen;                 // v: across the disk along the face normal
    vec2 sg = tan_a * vec2(dot(ns, e1), dot(ns, e2));
    float a_u = dot(sg, vec2(-f.y, f.x));
    float b_v = dot(sg, f);
    float t = -cg / glen;              // the triangle's horizon on v
    float all_w = 0.0, lit_w = 0.0;
    for (int k = 0; k < FACET_STRIPS; ++k) {
        float th = PI * ((float(k) + 0.5) / float(FACET_STRIPS) - 0.5);
        float u = sin(th), h = cos(th);
        float alpha = cs + a_u * u;
        all_w += h * positive_linear(alpha, b_v, -h, h);
        lit_w += h * positive_linear(alpha, b_v, clamp(t, -h, h), h);
    }
    // No part above the smooth horizon: the sliver that is gets a whole
    // answer (flat shading, cg = cs: lit).
    return clamp(all_w > 0.0 ? lit_w / all_w : (cg >= cs ? 1.0 : 0.0), 0.0, 1.0);
}
#endif

// facet_visibility() where the technique shadows at all (none shadows
// nothing, not even the receiver's own triangle) and FACET_STRIPS > 0, else 1.
// It is exact, not noise: the lighting pass keeps it out of the denoiser.
float facet_shadow(vec3 ns, vec3 n, vec3 l, float sin_a) {
#if TECHNIQUE != SHADOW_NONE && FACET_STRIPS > 0
    return facet_visibility(ns, n, l, sin_a);
#else
    return 1.0;
#endif
}

// Visibility of the light from a receiver at p with face normal n; sin_a is the
// sine of the light's angular radius. Technique none shadows nothing, not even
// the receiver's own triangle. noisy: whether the value carries the per-pixel
// rotated kernel's noise, for the denoiser (ao_blur.glsl): false where
// the answer was decided (no blocker, umbra, every tap agreeing over a kernel
// narrower than u_denoise_min_radius texels, where a chance agreement of the
// taps cannot stand for a wide penumbra's faint fringe, any PCSS kernel
// narrower than u_denoise_sharp_pixels on screen). pixel: the pixel's
// size at the receiver, metres. near: blockers nearer the receiver than
// this (metres along the ray) do not count, where the lighting pass's
// screen-space horizon stands for them.
float shadow_visibility(vec3 p, vec3 n, vec3 to_light, float sin_a, vec2 px, float pixel, float near, out bool noisy) {
    noisy = false;
#if TECHNIQUE == SHADOW_NONE
    return 1.0;
#else
    // Light wholly behind the triangle's own plane: the surface shadows itself.
    if (dot(n, to_light) <= -sin_a) return 0.0;
    Receiver r = make_receiver(p, n, to_light, near);
#if TECHNIQUE == SHADOW_HARD
    vec2 z = tap(r, vec2(0.0), false);
    return z.y >= z.x ? 1.0 : 0.0;
#else
    float angle = 6.28318530718 * ign(px);
#if TECHNIQUE == SHADOW_PCF
    float v = pcf(r, u_pcf_radius * u_texel, angle, false);
    // PCF's fixed kernel is blurred everywhere, as it always was.
    noisy = true;
    return v;
#else
    // PCSS 1: blocker search over the part of the map that can hold a blocker
    // between the receiver and the light's disk (nearest geometry bounds it).
#if MAP_KIND == MAP_ORTHO
    float search = u_light_size * max(r.dist - u_search_near, 0.0);
#else
    float search = u_light_size * max(1.0 / u_search_near - 1.0 / r.dist, 0.0);
#endif
    search = clamp(search, u_radius_min * u_texel, u_radius_max * u_texel);
    float c = cos(angle), s = sin(angle);
    mat2 rot = mat2(c, s, -s, c);
    // The receiver's own ray is always inside its cone: with it, a contact
    // blocker (whose cone is a texel wide) cannot fall between the taps.
    vec2 zc = tap(r, vec2(0.0), false);
    vec2 found = fast_kernel(r, search) ? blockers(r, rot, search, true) : blockers(r, rot, search, false);
    if (zc.y < zc.x) found = vec2(max(found.x, zc.y), found.y + 1.0);
    float count = found.y;
    // A search wider than u_denoise_min_radius texels that found nothing may
    // have missed the few blockers of a wide penumbra's fringe (and one that
    // found only blockers may sit in its inner rim): there the early-outs are
    // as noisy as the filter, and the denoiser must blur them with it.
    bool narrow = search <= u_denoise_min_radius * u_texel;
    if (count == 0.0) { noisy = !narrow; return 1.0; }
    // Every tap blocked: the receiver is in the umbra (the filter would agree).
    if (count == float(GATHER * BLOCKER_TAPS + 1)) { noisy = !narrow; return 0.0; }
    // PCSS 2: penumbra w = (d_r - d_b) W_light / d_b at the receiver, as a
    // radius in the map, for the blocker nearest the receiver, not the
    // average blocker: where a far and a near blocker overlap (a tall pole's
    // wide penumbra across a short pole's shadow) the average's wide kernel
    // smeared the near one's sharp shadow over the far one's penumbra, and
    // the narrow kernel's taps stand for the far blockers too, where the
    // rays pass them (filter_tap()). The average weighted by 1 / cone it
    // replaces scored lower, and weights of the cone's power -2, -3, -5
    // higher each, the nearest blocker highest: pcss_contact without
    // filter_tap()'s second tap, contact_shadows 0.9712 -> 0.9730,
    // box_on_plane 0.9804 -> 0.9844 SSIM (with it 0.9769, 0.9860).
    float d_blocker = found.x;
#if MAP_KIND == MAP_ORTHO
    float radius = max(r.dist - d_blocker, 0.0) * u_light_size;
#else
    float d_b = max(d_blocker, 1e-4);
    float radius = u_light_size * max(r.dist - d_b, 0.0) / (d_b * r.dist);
#endif
    radius = clamp(radius, u_radius_min * u_texel, u_radius_max * u_texel);
    // PCSS 3: filter over the penumbra (other rotation than the search).
    float v = pcf(r, radius, angle + 2.39996323, true);
    // A penumbra at most u_denoise_sharp_pixels wide on the receiver (the
    // kernel's diameter in metres, stretched by the light's incidence) is a
    // sharp edge's antialiasing: blurring it only widens the edge.
#if MAP_KIND == MAP_ORTHO
    float width = 2.0 * radius;
#else
    float width = 2.0 * radius * r.dist;
#endif
    bool sharp = width * sqrt(1.0 + r.tan_theta * r.tan_theta) <= u_denoise_sharp_pixels * pixel;
    noisy = !sharp && ((v > 0.0 && v < 1.0) || radius > u_denoise_min_radius * u_texel);
    return v;
#endif
#endif
#endif
}
