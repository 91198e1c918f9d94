// The reduced-resolution cone gather brought to every G-buffer pixel: of the
// 2x2 gather pixels around it, a bilinear blend weighted by how alike their
// surfaces are (same kind, real or O; normals within a few tens of degrees;
// on the pixel's own plane within half a cell), so the gather does not bleed
// across edges. A pixel with no alike neighbour (a thin part of O, an edge)
// is listed for cone_unfilled.comp.glsl, which traces its own cones.
#include "common/volume.glsl"
#include "common/gather_grid.glsl"

uniform sampler2D u_pos_id;
uniform sampler2D u_normal;
uniform sampler2D u_gather;         // reduced resolution
uniform float u_first_object_id;    // ids from here on are O's (its pixels take E_rho, the others the delta)
// The pixels left unfilled, for cone_unfilled.comp.glsl.
#include "common/unfilled_list.glsl"

layout(location = 0) out vec4 out_irradiance;
layout(location = 1) out vec4 out_gather;

void main() {
    ivec2 st = ivec2(gl_FragCoord.xy);
    vec4 pos_id = texelFetch(u_pos_id, st, 0);
    if (pos_id.w == 0.0) { out_irradiance = vec4(0.0); out_gather = vec4(0.0); return; }
    bool object_px = pos_id.w >= u_first_object_id;
    vec3 n = texelFetch(u_normal, st, 0).xyz;
    // A real receiver that has the whole volume behind its plane: no cone (each
    // leaves within the hemisphere) enters it, so its delta is exactly zero
    // (common/cones.glsl), with no need to look at its neighbours.
    vec3 cell = volume_cell_coord(pos_id.xyz);
    vec3 far_corner = mix(vec3(0.0), vec3(float(u_lpv_resolution)), greaterThan(n, vec3(0.0)));
    if (!object_px && dot(n, far_corner - cell) <= 0.0) { out_irradiance = vec4(0.0); out_gather = vec4(0.0); return; }
    ivec2 gather_size = textureSize(u_gather, 0);
    vec2 q = (vec2(st) + 0.5) / float(u_scale) - 0.5;
    ivec2 q0 = ivec2(floor(q));
    vec2 f = q - vec2(q0);
    vec3 sum = vec3(0.0);
    float weight = 0.0;
    for (int j = 0; j < 2; ++j) {
        for (int i = 0; i < 2; ++i) {
            ivec2 g = clamp(q0 + ivec2(i, j), ivec2(0), gather_size - 1);
            ivec2 r = representative(g);
            vec4 r_pos = texelFetch(u_pos_id, r, 0);
            if (r_pos.w == 0.0 || (r_pos.w >= u_first_object_id) != object_px) continue;
            vec3 r_n = texelFetch(u_normal, r, 0).xyz;
            float alike = pow(max(dot(n, r_n), 0.0), 8.0)
                * exp(-abs(dot(n, r_pos.xyz - pos_id.xyz)) / (0.5 * u_cell_size_m));
            float w = (i == 1 ? f.x : 1.0 - f.x) * (j == 1 ? f.y : 1.0 - f.y) * alike + 1e-6 * alike;
            sum += w * texelFetch(u_gather, g, 0).rgb;
            weight += w;
        }
    }
    vec3 e = vec3(0.0);
    if (weight > 0.0) {
        e = sum / weight;
    } else {
        uint i = atomicAdd(count, 1u);
        uint group = uint(UNFILLED_GROUP_SIZE);
        if (i % group == 0u) atomicMax(groups_x, min(i / group + 1u, uint(MAX_UNFILLED_GROUPS)));
        pixels[i] = uint(st.x) | (uint(st.y) << 16);
    }
    out_irradiance = vec4(e, 0.0);
    out_gather = vec4(e, 0.0);
}
