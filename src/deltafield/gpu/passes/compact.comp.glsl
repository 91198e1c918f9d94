// Deterministic compaction of the RSM texels whose object id differs between
// rho and mu: only those inject anything (identical texels cancel exactly).
// Row by row, so the list is in texel order every run and the blending that
// follows sums in the same order.
//   stage 0: one invocation per row counts its differing texels
//   stage 1: one invocation scans the row counts into offsets and writes the
//            indirect draw command (u_points_per_texel points a texel)
//   stage 2: one invocation per row writes its texels' indices at its offset
layout(local_size_x = 64) in;

uniform sampler2D u_rho_pos_id;
uniform sampler2D u_mu_pos_id;
uniform int u_rsm_resolution;
uniform int u_stage;
uniform uint u_points_per_texel;   // the injection's (inject.py: InjectPass)

layout(std430, binding = 0) buffer RowCounts { uint row_count[]; };
layout(std430, binding = 1) buffer RowOffsets { uint row_offset[]; };
layout(std430, binding = 2) buffer DrawCommand { uint draw_count; uint draw_instances; uint draw_first; uint draw_base_instance; };
layout(std430, binding = 3) buffer Texels { uint texel_index[]; };

bool differs(ivec2 st) {
    return texelFetch(u_rho_pos_id, st, 0).w != texelFetch(u_mu_pos_id, st, 0).w;
}

void main() {
    int row = int(gl_GlobalInvocationID.x);
    if (u_stage == 1) {
        if (row != 0) return;
        uint total = 0u;
        for (int r = 0; r < u_rsm_resolution; ++r) {
            row_offset[r] = total;
            total += row_count[r];
        }
        draw_count = u_points_per_texel * total;
        draw_instances = 1u;
        draw_first = 0u;
        draw_base_instance = 0u;
        return;
    }
    if (row >= u_rsm_resolution) return;
    uint n = 0u;
    uint base = u_stage == 2 ? row_offset[row] : 0u;
    for (int x = 0; x < u_rsm_resolution; ++x) {
        if (differs(ivec2(x, row))) {
            if (u_stage == 2) texel_index[base + n] = uint(row * u_rsm_resolution + x);
            n += 1u;
        }
    }
    if (u_stage == 0) row_count[row] = n;
}
