// Composite: background + the delta on real surfaces; O lit directly
// (shadow-mapped) and indirectly (the LPV of mu and the delta's indirect part);
// background where nothing is. A method picks its variant (composite.py):
//   RECEIVER_VOLUME       real surfaces read the delta volume (triple 0)
//   SHADOW_MAPPED_DELTA   real surfaces add E_rho - E_mu of the shadow maps
//   OBJECT_VOLUME_LIGHT   O is lit indirectly by the volumes
const bool receiver_volume = bool(RECEIVER_VOLUME);
const bool shadow_mapped_delta = bool(SHADOW_MAPPED_DELTA);
const bool object_volume_light = bool(OBJECT_VOLUME_LIGHT);
#include "common/sh.glsl"
#include "common/volume.glsl"

uniform sampler2D u_background;     // linear radiance, row 0 = top
uniform sampler2D u_pos_id;
uniform sampler2D u_normal;
uniform sampler2D u_albedo;
uniform sampler2D u_direct_irradiance;     // shadow-mapped with rho's maps
uniform sampler2D u_direct_irradiance_mu;  // shadow-mapped with mu's maps (SHADOW_MAPPED_DELTA)
uniform sampler2D u_remap;          // output pixel -> pinhole pixel (distortion)
uniform sampler2D u_coverage;       // O's share of the samples of each fine pixel: u_coverage_scale per side of a pinhole pixel
uniform int u_coverage_scale;
uniform ivec4 u_object_region;      // (x, y, width, height) pinhole pixels O can cover
uniform bool u_use_coverage;        // false: O covers the pixels whose centre it covers, whole
uniform sampler3D u_delta_r, u_delta_g, u_delta_b;     // DLPV (accumulated); indirect only with SHADOW_MAPPED_DELTA
uniform sampler3D u_lpv_mu_r, u_lpv_mu_g, u_lpv_mu_b;  // regular LPV of mu's VPLs
uniform sampler3D u_delta_ind_r, u_delta_ind_g, u_delta_ind_b;  // indirect part of the delta
uniform float u_lookup_offset_cells;
uniform float u_exposure;
uniform int u_mode;                 // the panel: 0 composite, 1 no illumination, 2 delta only, 3 render (no photo)
uniform ivec2 u_gbuffer_size;

layout(location = 0) out vec4 out_radiance;

vec3 volume_irradiance(sampler3D r, sampler3D g, sampler3D b, vec3 pos_world, vec3 n) {
    vec3 cell = volume_cell_coord(pos_world + n * (u_lookup_offset_cells * u_cell_size_m));
    if (!volume_contains(cell)) return vec3(0.0);
    vec3 uvw = cell / float(u_lpv_resolution);
    vec4 lobe = sh_clamped_cos(-n);
    vec3 e = vec3(dot(texture(r, uvw), lobe), dot(texture(g, uvw), lobe), dot(texture(b, uvw), lobe));
    // Radiance ~ intensity / s^2 (docs/design.md section 3).
    return e / (u_cell_size_m * u_cell_size_m);
}

// Offsets to a pixel's neighbours, the four edge-sharing ones first: where an
// edge pixel's centre shows one side, its other side is taken from the nearest.
const ivec2 NEIGHBOURS[8] = ivec2[8](ivec2(1, 0), ivec2(-1, 0), ivec2(0, 1), ivec2(0, -1),
                                     ivec2(1, 1), ivec2(-1, 1), ivec2(1, -1), ivec2(-1, -1));

bool is_object(ivec2 st) {
    return texelFetch(u_pos_id, st, 0).w != 0.0 && texelFetch(u_albedo, st, 0).a > 0.5;
}

bool in_gbuffer(ivec2 st) {
    return all(greaterThanEqual(st, ivec2(0))) && all(lessThan(st, u_gbuffer_size));
}

// O lit directly (shadow-mapped) and, with the volumes, indirectly: its radiance at G-buffer pixel st.
vec3 object_radiance(ivec2 st) {
    vec3 p = texelFetch(u_pos_id, st, 0).xyz;
    vec3 n = texelFetch(u_normal, st, 0).xyz;
    vec3 albedo = texelFetch(u_albedo, st, 0).rgb;
    vec3 e_direct = texelFetch(u_direct_irradiance, st, 0).rgb;
    // Without volumes O gets its direct light only.
    vec3 e_ind = !object_volume_light ? vec3(0.0) :
        volume_irradiance(u_lpv_mu_r, u_lpv_mu_g, u_lpv_mu_b, p, n)
        + volume_irradiance(u_delta_ind_r, u_delta_ind_g, u_delta_ind_b, p, n);
    return albedo / SH_PI * (e_direct + max(e_ind, vec3(0.0)));
}

// The photo's pixel with the delta of the real surface at G-buffer pixel st (none there: the photo).
vec3 real_radiance(vec3 background, ivec2 st) {
    vec4 pos_id = in_gbuffer(st) ? texelFetch(u_pos_id, st, 0) : vec4(0.0);
    if (pos_id.w == 0.0 || u_mode == 1) return background;
    vec3 p = pos_id.xyz;
    vec3 n = texelFetch(u_normal, st, 0).xyz;
    vec3 albedo = texelFetch(u_albedo, st, 0).rgb;
    vec3 e_delta = !receiver_volume ? vec3(0.0) : volume_irradiance(u_delta_r, u_delta_g, u_delta_b, p, n);
    if (shadow_mapped_delta) {
        // The crisp direct delta: what O's shadow maps take away.
        e_delta += texelFetch(u_direct_irradiance, st, 0).rgb - texelFetch(u_direct_irradiance_mu, st, 0).rgb;
    }
    return background + albedo * e_delta / SH_PI;
}

// The nearest neighbour of st that is (want_object) or is not O, the four
// edge-sharing ones first; found false where none is.
ivec2 nearest_side(ivec2 st, bool want_object, out bool found) {
    for (int k = 0; k < 8; ++k) {
        ivec2 q = st + NEIGHBOURS[k];
        if (in_gbuffer(q) && is_object(q) == want_object) {
            found = true;
            return q;
        }
    }
    found = false;
    return st;
}

// O's share of pinhole pixel st: the mean of its fine coverage texels (zero outside O's screen box).
float coverage_of(ivec2 st) {
    if (any(lessThan(st, u_object_region.xy)) || any(greaterThanEqual(st, u_object_region.xy + u_object_region.zw)))
        return 0.0;
    float sum = 0.0;
    for (int j = 0; j < u_coverage_scale; ++j)
        for (int i = 0; i < u_coverage_scale; ++i)
            sum += texelFetch(u_coverage, st * u_coverage_scale + ivec2(i, j), 0).r;
    return sum / float(u_coverage_scale * u_coverage_scale);
}

void main() {
    ivec2 out_px = ivec2(gl_FragCoord.xy);
    vec3 background = texelFetch(u_background, out_px, 0).rgb;
    vec2 src = texelFetch(u_remap, out_px, 0).xy;
    ivec2 st = ivec2(floor(src + 0.5));
    bool inside = in_gbuffer(st);
    vec3 result;
    if (u_mode == 3) {
        // The real scene alone, lit directly (the LPV of mu ends at the volume's
        // faces, which would show as steps in a photo-like image).
        vec4 pos_id = inside ? texelFetch(u_pos_id, st, 0) : vec4(0.0);
        result = pos_id.w == 0.0 ? vec3(0.0) : texelFetch(u_albedo, st, 0).rgb / SH_PI
                                               * texelFetch(u_direct_irradiance, st, 0).rgb;
    } else {
        bool centre_on_object = inside && is_object(st);
        // O's share of the pixel: the multisampled coverage, or all or nothing by its centre.
        float c = !u_use_coverage ? (centre_on_object ? 1.0 : 0.0) : (inside ? coverage_of(st) : 0.0);
        // A pixel O covers in part takes its other side from the nearest neighbour showing it.
        bool found = false;
        if (centre_on_object) {
            vec3 object = object_radiance(st);
            ivec2 other = c < 1.0 ? nearest_side(st, false, found) : st;
            result = c < 1.0 ? mix(real_radiance(background, found ? other : ivec2(-1)), object, c) : object;
        } else {
            vec3 real = real_radiance(background, inside ? st : ivec2(-1));
            ivec2 other = (c > 0.0 && inside) ? nearest_side(st, true, found) : st;
            result = found ? mix(real, object_radiance(other), c) : real;
        }
    }
    // Radiance cannot go below zero; the volume itself is never clamped.
    // A render of the real scene becomes the photo: exposure applies once, at the end.
    out_radiance = vec4(max(result, vec3(0.0)) * (u_mode == 3 ? 1.0 : u_exposure), 1.0);
}
