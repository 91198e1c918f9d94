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

void main() {
    ivec2 out_px = ivec2(gl_FragCoord.xy);
    vec3 background = texelFetch(u_background, out_px, 0).rgb;
    vec2 src = texelFetch(u_remap, out_px, 0).xy;
    ivec2 st = ivec2(floor(src + 0.5));
    bool inside = all(greaterThanEqual(st, ivec2(0))) && all(lessThan(st, u_gbuffer_size));
    vec4 pos_id = inside ? texelFetch(u_pos_id, st, 0) : vec4(0.0);
    vec3 result;
    if (pos_id.w == 0.0) {
        result = u_mode == 3 ? vec3(0.0) : background;
    } else {
        vec3 p = pos_id.xyz;
        vec3 n = texelFetch(u_normal, st, 0).xyz;
        vec4 albedo = texelFetch(u_albedo, st, 0);
        bool synthetic = albedo.a > 0.5;
        vec3 e_direct = texelFetch(u_direct_irradiance, st, 0).rgb;
        if (u_mode == 3) {
            // Direct light only: the LPV of mu ends at the volume's faces, which
            // would show as steps in a photo-like image.
            result = albedo.rgb / SH_PI * e_direct;
        } else if (synthetic) {
            // Without volumes O gets its direct light only.
            vec3 e_ind = !object_volume_light ? vec3(0.0) :
                volume_irradiance(u_lpv_mu_r, u_lpv_mu_g, u_lpv_mu_b, p, n)
                + volume_irradiance(u_delta_ind_r, u_delta_ind_g, u_delta_ind_b, p, n);
            result = albedo.rgb / SH_PI * (e_direct + max(e_ind, vec3(0.0)));
        } else if (u_mode == 1) {
            result = background;
        } else {
            vec3 e_delta = !receiver_volume ? vec3(0.0) : volume_irradiance(u_delta_r, u_delta_g, u_delta_b, p, n);
            if (shadow_mapped_delta) {
                // The crisp direct delta: what O's shadow maps take away.
                e_delta += e_direct - texelFetch(u_direct_irradiance_mu, st, 0).rgb;
            }
            result = background + albedo.rgb * e_delta / SH_PI;
        }
    }
    // Radiance cannot go below zero; the volume itself is never clamped.
    // A render of the real scene becomes the photo: exposure applies once, at the end.
    out_radiance = vec4(max(result, vec3(0.0)) * (u_mode == 3 ? 1.0 : u_exposure), 1.0);
}
