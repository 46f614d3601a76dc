// Vertex-stage helpers for meshes drawn instanced (a PointInstancer prototype,
// INSTANCED 1, declared by the including program): per-copy model and normal
// matrices come as instance attributes; without INSTANCED both are the identity.
#if defined(VERTEX_SHADER)
#if INSTANCED
in mat4 in_model;
in mat3 in_normal_matrix;
#endif

vec3 instance_position(vec3 p) {
#if INSTANCED
    return (in_model * vec4(p, 1.0)).xyz;
#else
    return p;
#endif
}

// Normalised per vertex, as the loader stores world normals: the same
// interpolation as a copy baked on the CPU.
vec3 instance_normal(vec3 n) {
#if INSTANCED
    return normalize(in_normal_matrix * n);
#else
    return n;
#endif
}
#endif
