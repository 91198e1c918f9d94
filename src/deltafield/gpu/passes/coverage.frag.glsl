// O's coverage: each sample of a multisampled target holds 1 where O is the
// nearest surface and 0 where a real one is (or nothing); the resolve averages them.
in vec3 v_pos_world;
in vec3 v_normal_world;
in vec2 v_uv;

uniform bool u_synthetic;

layout(location = 0) out vec4 out_coverage;

void main() {
    out_coverage = vec4(u_synthetic ? 1.0 : 0.0, 0.0, 0.0, 1.0);
}
