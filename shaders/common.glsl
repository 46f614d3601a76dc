// Shared helpers. PI, the luminance weights and every technique/kind code are
// shared constants passed from Python (rtcompare.gl.renderer.SHARED_CONSTANTS).

float luminance(vec3 c) { return dot(c, vec3(LUM_R, LUM_G, LUM_B)); }

// Interleaved gradient noise (Jimenez 2014): a per-pixel value in [0, 1) whose
// neighbours differ strongly, so rotated tap patterns decorrelate between pixels.
float ign(vec2 px) { return fract(52.9829189 * fract(dot(px, vec2(0.06711056, 0.00583715)))); }

// The "mirror" wrap of a texture coordinate into [0, 1] (material.glsl's
// textures, raytrace.glsl's cut-out masks).
float mirror_wrap(float x) { return 1.0 - abs(mod(x, 2.0) - 1.0); }

// World position of a pixel centre from its view depth (G-buffer target 0):
// the G-buffer stores one float instead of a position, which halves its cost.
uniform mat4 u_world_from_view;
uniform vec2 u_proj_scale;      // (P[0][0], P[1][1]) of the camera projection
uniform vec2 u_frame_size;      // render-target size in pixels

vec3 view_position(vec2 frag, float depth) {
    vec2 ndc = frag / u_frame_size * 2.0 - 1.0;
    return vec3(ndc / u_proj_scale * depth, -depth);
}

vec3 world_position(vec2 frag, float depth) {
    return (u_world_from_view * vec4(view_position(frag, depth), 1.0)).xyz;
}

// The pixel a view-space point projects to (gl_FragCoord units); false when
// the point is behind the camera or off the frame. Marches through the depth
// buffer (ssao.glsl, lighting.glsl's contact rays) stop there.
bool view_to_frag(vec3 q, out vec2 frag) {
    frag = vec2(-1.0);
    if (q.z >= 0.0) return false;
    frag = (q.xy * u_proj_scale / -q.z + 1.0) * (0.5 * u_frame_size);
    return all(greaterThanEqual(frag, vec2(0.0))) && all(lessThan(frag, u_frame_size));
}

// Two unit vectors spanning the plane across a light's direction l (the
// light's disk seen from the receiver), for sampling that disk.
void disk_frame(vec3 l, out vec3 e1, out vec3 e2) {
    e1 = normalize(abs(l.x) < 0.9 ? cross(l, vec3(1.0, 0.0, 0.0)) : cross(l, vec3(0.0, 1.0, 0.0)));
    e2 = cross(l, e1);
}

// An orthonormal basis around a unit vector (Duff et al. 2017).
void basis(vec3 n, out vec3 t, out vec3 b) {
    float s = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + n.z);
    float c = n.x * n.y * a;
    t = vec3(1.0 + s * n.x * n.x * a, s * c, -s * n.x);
    b = vec3(c, s + n.y * n.y * a, -n.y);
}

// Octahedral unit-vector encoding (Cigolle et al. 2014): two numbers in [-1, 1]
// for a unit vector, so that the G-buffer's face normal fits in two spare half-float
// channels (about 5e-4 rad apart at most, as three half floats were).
vec2 oct_encode(vec3 n) {
    n /= abs(n.x) + abs(n.y) + abs(n.z);
    vec2 p = n.xy;
    if (n.z < 0.0) p = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    return p;
}

vec3 oct_decode(vec2 p) {
    vec3 n = vec3(p, 1.0 - abs(p.x) - abs(p.y));
    float t = max(-n.z, 0.0);
    n.xy -= vec2(n.x >= 0.0 ? t : -t, n.y >= 0.0 ? t : -t);
    return normalize(n);
}
