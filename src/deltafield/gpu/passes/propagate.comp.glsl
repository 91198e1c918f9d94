// One propagation step (Kaplanyan & Dachsbacher 2010, 6 neighbours x 5 faces),
// gathered: each cell sums what its 6 neighbours send it. Iterated on the
// accumulation, A_{k+1} = V + P A_k, which after N steps is V + P V + ... +
// P^N V. Never clamped: the delta field may be negative. All VOLUMES fields of
// the set step together (cell-major storage).
// The transfer matrices of the 6 directions share 5 numbers (by symmetry): for
// light travelling along +k, M = e*I except M[0][0] = a, M[0][k] = b,
// M[k][0] = c, M[k][k] = d; along -k, b and c change sign. propagate.py
// extracts them from gpu/sh.py's matrices and checks that structure.
layout(local_size_x = LOCAL_X, local_size_y = LOCAL_Y, local_size_z = LOCAL_Z) in;

uniform float u_a, u_b, u_c, u_d, u_e;
uniform int u_lpv_resolution;

const int CHANNELS = 3 * VOLUMES;   // vec4s per cell

layout(std430, binding = 0) readonly buffer Src { vec4 src[]; };         // A_k
layout(std430, binding = 1) writeonly buffer Dst { vec4 dst[]; };        // A_{k+1}
layout(std430, binding = 2) readonly buffer Injected { vec4 injected[]; };  // V
// O's opacity per cell (occlusion.py); light entering a cell loses that share.
layout(std430, binding = 3) readonly buffer Opacity { float opacity[]; };
uniform int u_occluded_fields;     // fields 0 .. u_occluded_fields-1 are blocked by O

int cell_base(ivec3 c) { return ((c.z * u_lpv_resolution + c.y) * u_lpv_resolution + c.x) * CHANNELS; }

void main() {
    ivec3 cell = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(cell, ivec3(u_lpv_resolution)))) return;
    vec4 gathered[CHANNELS];
    for (int ch = 0; ch < CHANNELS; ++ch) gathered[ch] = vec4(0.0);
    for (int k = 0; k < 3; ++k) {
        ivec3 step_ = ivec3(0);
        step_[k] = 1;
        // p: the neighbour behind along +k (sends along +k); m: the one ahead.
        ivec3 behind = cell - step_;
        ivec3 ahead = cell + step_;
        bool has_p = behind[k] >= 0;
        bool has_m = ahead[k] < u_lpv_resolution;
        int base_p = cell_base(behind);
        int base_m = cell_base(ahead);
        for (int ch = 0; ch < CHANNELS; ++ch) {
            vec4 p = has_p ? src[base_p + ch] : vec4(0.0);
            vec4 m = has_m ? src[base_m + ch] : vec4(0.0);
            vec4 s = p + m;
            vec4 dlt = p - m;
            vec4 term = u_e * s;
            term.x = u_a * s.x + u_b * dlt[k + 1];
            term[k + 1] = u_c * dlt.x + u_d * s[k + 1];
            gathered[ch] += term;
        }
    }
    int base = cell_base(cell);
    if (u_occluded_fields > 0) {
        float transmitted = 1.0 - opacity[(cell.z * u_lpv_resolution + cell.y) * u_lpv_resolution + cell.x];
        for (int ch = 0; ch < 3 * u_occluded_fields; ++ch) gathered[ch] *= transmitted;
    }
    for (int ch = 0; ch < CHANNELS; ++ch) {
        dst[base + ch] = injected[base + ch] + gathered[ch];
    }
}
