// Shared helpers. PI, the luminance weights and every technique/kind code are
// shared constants passed from Python (rtcompare.gl.renderer.SHARED_CONSTANTS).

float luminance(vec3 c) { return dot(c, vec3(LUM_R, LUM_G, LUM_B)); }

// Interleaved gradient noise (Jimenez 2014): a per-pixel value in [0, 1) whose
// neighbours differ strongly, so rotated tap patterns decorrelate between pixels.
float ign(vec2 px) { return fract(52.9829189 * fract(dot(px, vec2(0.06711056, 0.00583715)))); }

// An orthonormal basis around a unit vector (Duff et al. 2017).
void basis(vec3 n, out vec3 t, out vec3 b) {
    float s = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + n.z);
    float c = n.x * n.y * a;
    t = vec3(1.0 + s * n.x * n.x * a, s * c, -s * n.x);
    b = vec3(c, s + n.y * n.y * a, -n.y);
}
