// Injection: every RSM texel becomes points splatted into a 2D atlas of the
// volume (z slices tiled), summed by additive blending. Blending happens in
// primitive order per pixel, so the sum is the same every run.
//
// Delta mode (two-step injection), 4 points per texel index:
//   0: rho indirect (+)   1: mu indirect (-)   2: rho direct (+)   3: mu direct (-)
// (OBJECT_SPLIT, VPLs only: the first 2.)
// A texel whose object id is the same in rho and mu injects identical light
// twice with opposite signs: it is skipped, which is exact. compact.comp.glsl
// lists the others, so the cost follows O's footprint, not the RSM's size.
// Regular mode: the whole field of one RSM (bound as rho), positive, 2 points
// per texel: its VPL (term 0) and its direct light (term 2).
#include "common/sh.glsl"
#include "common/volume.glsl"
#include "common/atlas.glsl"

uniform sampler2D u_rho_pos_id;
uniform sampler2D u_rho_normal;
uniform sampler2D u_rho_flux;
uniform sampler2D u_rho_flux_in;
uniform sampler2D u_mu_pos_id;
uniform sampler2D u_mu_normal;
uniform sampler2D u_mu_flux;
uniform sampler2D u_mu_flux_in;

uniform int u_rsm_resolution;
// Delta mode draws 4 points per entry of this list (compact.comp.glsl).
layout(std430, binding = 3) readonly buffer Texels { uint texel_index[]; };
const bool delta_mode = bool(DELTA_MODE);   // the variant (inject.py compiles both)
uniform float u_vpl_offset_cells;
uniform float u_lookup_offset_cells;
uniform bool u_direct_rho_term;    // false: only the light that O takes from the real surfaces
uniform ivec2 u_atlas_size;

flat out vec4 v_coef_r;
flat out vec4 v_coef_g;
flat out vec4 v_coef_b;
// 1: the point goes into the first atlas triple only (a direct term; with
// OBJECT_SPLIT, a VPL on O), 0: into both.
flat out float v_direct;
#ifndef OBJECT_SPLIT
#define OBJECT_SPLIT 0
#endif
// OBJECT_SPLIT (dvct): VPLs only, O's own (rho texels on O) in the first
// triple alone, every other VPL (+ and -) in the second alone.
uniform float u_first_object_id;

void discard_point() {
    gl_Position = vec4(2.0, 2.0, 2.0, 1.0);   // outside the clip volume
    gl_PointSize = 1.0;
    v_coef_r = v_coef_g = v_coef_b = vec4(0.0);
    v_direct = 0.0;
}

const int DELTA_POINTS = OBJECT_SPLIT != 0 ? 2 : 4;   // inject.py: InjectPass.points_per_texel

void main() {
    int texel = delta_mode ? int(texel_index[gl_VertexID / DELTA_POINTS]) : gl_VertexID / 2;
    int term = delta_mode ? gl_VertexID % DELTA_POINTS : 2 * (gl_VertexID % 2);
    ivec2 st = ivec2(texel % u_rsm_resolution, texel / u_rsm_resolution);

    bool from_mu = (term == 1 || term == 3);
    vec4 pos_id = from_mu ? texelFetch(u_mu_pos_id, st, 0) : texelFetch(u_rho_pos_id, st, 0);
    if (delta_mode) {
        float other_id = from_mu ? texelFetch(u_rho_pos_id, st, 0).w : texelFetch(u_mu_pos_id, st, 0).w;
        if (other_id == pos_id.w) { discard_point(); return; }
    }
    if (pos_id.w == 0.0) { discard_point(); return; }
    if (delta_mode && term == 2 && !u_direct_rho_term) { discard_point(); return; }
#if OBJECT_SPLIT
    if (term >= 2) { discard_point(); return; }
#endif

    vec3 pos_world = pos_id.xyz;
    float sign_ = from_mu ? -1.0 : 1.0;
    vec3 point_world;
    vec3 rgb;
    vec4 lobe;
    if (term < 2) {
        vec3 n = from_mu ? texelFetch(u_mu_normal, st, 0).xyz : texelFetch(u_rho_normal, st, 0).xyz;
        rgb = from_mu ? texelFetch(u_mu_flux, st, 0).rgb : texelFetch(u_rho_flux, st, 0).rgb;
        point_world = pos_world + n * (u_vpl_offset_cells * u_cell_size_m);
        lobe = sh_diffuse_emitter(1.0, n);
        v_direct = OBJECT_SPLIT != 0 && !from_mu && pos_id.w >= u_first_object_id ? 1.0 : 0.0;
    } else {
        // The light's flux arriving at the surface: where O blocks the light,
        // rho's texel lies on O and mu's on the real surface behind it, so the
        // difference is O's shadow. It sits in front of the surface (the RSM's
        // normal faces the light), where the surface's own lookup reads it, in
        // the lobe that lookup reads in full.
        vec3 n = from_mu ? texelFetch(u_mu_normal, st, 0).xyz : texelFetch(u_rho_normal, st, 0).xyz;
        rgb = from_mu ? texelFetch(u_mu_flux_in, st, 0).rgb : texelFetch(u_rho_flux_in, st, 0).rgb;
        point_world = pos_world + n * (u_lookup_offset_cells * u_cell_size_m);
        lobe = sh_arriving(1.0, n);
        v_direct = 1.0;
    }
    vec3 cell_f = floor(volume_cell_coord(point_world));
    if (!volume_contains(cell_f + 0.5)) { discard_point(); return; }
    ivec3 cell = ivec3(cell_f);
    vec2 pixel = vec2(atlas_texel(cell, u_lpv_resolution)) + 0.5;
    gl_Position = vec4(pixel / vec2(u_atlas_size) * 2.0 - 1.0, 0.0, 1.0);
    gl_PointSize = 1.0;
    v_coef_r = sign_ * rgb.r * lobe;
    v_coef_g = sign_ * rgb.g * lobe;
    v_coef_b = sign_ * rgb.b * lobe;
}
