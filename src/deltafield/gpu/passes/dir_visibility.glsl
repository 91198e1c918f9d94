// VPL visibility against O for the DIR gather (dir_visibility = "object";
// oracle/dir.py: transmittance_numpy is the oracle). O's opacity volume on the
// LPV grid is read as coverage: a step of one cell lets 1 - alpha through, so a
// step of dt lets (1 - alpha)^(dt / cell) through (alpha trilinear).
#include "common/volume.glsl"

const float T_MIN = 0.01;          // the march stops once this little gets through
const int MAX_STEPS = 1024;        // more than any box of a 256^3 grid's cells needs

uniform sampler3D u_object_coverage;  // level 0, trilinear, clamped
// Where the coverage can be non-zero: O's non-empty cells, grown by the half
// cell trilinear filtering reaches. Outside it T is exactly 1.
uniform vec3 u_object_lo_world;
uniform vec3 u_object_hi_world;
uniform float u_object_skip_m;        // O's cells this near a receiver on O are left out

// Transmittance through O from a to b, leaving out skip_a next to a and skip_b
// next to b; the march is bounded to the part of the segment in O's box.
float segment_transmittance(vec3 a, vec3 b, float skip_a, float skip_b) {
    if (any(greaterThan(min(a, b), u_object_hi_world)) || any(lessThan(max(a, b), u_object_lo_world))) return 1.0;
    vec3 d = b - a;
    float len = length(d);
    if (len <= 0.0) return 1.0;
    vec3 dir = d / len;
    float t_lo = skip_a, t_hi = len - skip_b;
    for (int i = 0; i < 3; ++i) {
        // An axis the segment runs along lies inside the box's slab (the test above).
        if (abs(dir[i]) < 1e-12) continue;
        float t0 = (u_object_lo_world[i] - a[i]) / dir[i];
        float t1 = (u_object_hi_world[i] - a[i]) / dir[i];
        t_lo = max(t_lo, min(t0, t1));
        t_hi = min(t_hi, max(t0, t1));
    }
    if (t_hi <= t_lo) return 1.0;
    float s = u_cell_size_m;
    int steps = min(max(int(ceil((t_hi - t_lo) / s)), 1), MAX_STEPS);
    float dt = (t_hi - t_lo) / float(steps);
    float n_cells = float(u_lpv_resolution);
    float t = 1.0;
    for (int i = 0; i < steps; ++i) {
        vec3 cell = volume_cell_coord(a + (t_lo + (float(i) + 0.5) * dt) * dir);
        float alpha = textureLod(u_object_coverage, cell / n_cells, 0.0).r;
        t *= pow(1.0 - alpha, dt / s);
        if (t < T_MIN) break;
    }
    return t;
}

// Transmittance of VPL k's light to a receiver at p (on O: receiver_on_object);
// 1 for a VPL not tested (dir_gather.frag.glsl).
float vpl_transmittance(int k, vec3 p, bool receiver_on_object) {
    if (vpl[3 * k + 1].w < 0.5) return 1.0;
    return segment_transmittance(vpl[3 * k].xyz, p, 0.0, receiver_on_object ? u_object_skip_m : 0.0);
}
