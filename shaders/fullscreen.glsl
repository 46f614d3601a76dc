// Vertex stage of a full-screen pass: one triangle covering the viewport, no
// vertex buffer. Fragment stages read their inputs with texelFetch at
// gl_FragCoord (pixel centres), so no interpolated varyings are needed.
#if defined(VERTEX_SHADER)
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
#endif
