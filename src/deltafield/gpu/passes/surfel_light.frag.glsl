// The environment's light on surfels (surfel_light.py): each texel of the
// surfel textures is a patch of surface; its irradiance from the environment by
// the cones (common/cones.glsl with CONE_EMISSION 0: the extinction only), in rho and in mu,
// written as one RSM texel (rsm.frag.glsl's layout) of the chosen world.
#include "common/cones.glsl"

uniform sampler2D u_surfel_pos_id;      // world position, object id (0: none)
uniform sampler2D u_surfel_normal;      // the side that emits, unit
uniform sampler2D u_surfel_albedo_area; // albedo, area (m^2)
uniform float u_first_object_id;
uniform bool u_rho;                     // true: rho's RSM, false: mu's

layout(location = 0) out vec4 out_pos_id;
layout(location = 1) out vec4 out_normal;
layout(location = 2) out vec4 out_flux;
layout(location = 3) out vec4 out_flux_in;

void main() {
    ivec2 st = ivec2(gl_FragCoord.xy);
    vec4 pos_id = texelFetch(u_surfel_pos_id, st, 0);
    vec3 n = texelFetch(u_surfel_normal, st, 0).xyz;
    vec4 albedo_area = texelFetch(u_surfel_albedo_area, st, 0);
    bool on_object = pos_id.w >= u_first_object_id;
    out_pos_id = vec4(0.0);
    out_normal = vec4(0.0);
    out_flux = vec4(0.0);
    out_flux_in = vec4(0.0);
    if (pos_id.w == 0.0 || (on_object && !u_rho)) return;   // O is not in mu
    vec3 e_rho, e_mu;
    cone_trace_pair(pos_id.xyz, n, on_object, e_rho, e_mu);
    vec3 flux_in = (u_rho ? e_rho : e_mu) * albedo_area.a;
    // The compaction (compact.comp.glsl) injects only texels whose ids differ
    // between rho and mu: a real surfel O shades is a different emitter in rho.
    float id = pos_id.w + ((u_rho && !on_object && e_rho != e_mu) ? 0.5 : 0.0);
    out_pos_id = vec4(pos_id.xyz, id);
    out_normal = vec4(n, 0.0);
    out_flux = vec4(albedo_area.rgb * flux_in, 0.0);
    out_flux_in = vec4(flux_in, 0.0);
}
