#include "common/material.glsl"
#include "common/light.glsl"

in vec3 v_pos_world;
in vec3 v_normal_world;
in vec2 v_uv;

uniform float u_object_id;        // 0 is reserved for "no geometry"
uniform float u_texel_area_m2;    // directional: area of one texel perpendicular to the light
uniform float u_texel_tan_size;   // spot: texel edge on the tan plane (2 tan(half fov) / res)
uniform mat3 u_light_basis;       // spot: rows = right, up, forward of the light frame

layout(location = 0) out vec4 out_pos_id;     // world position, object id
layout(location = 1) out vec4 out_normal;     // world normal facing the light
layout(location = 2) out vec4 out_flux;       // reflected flux (W), RGB
layout(location = 3) out vec4 out_flux_in;    // flux of the light reaching the texel (W), RGB

void main() {
    vec3 n = normalize(v_normal_world);
    vec3 travel;
    vec3 flux_in;
    if (u_light_kind == 0) {
        travel = u_light_dir_world;
        // The texel's beam of cross-section A_t carries E * A_t whatever the
        // surface's slope: the slope spreads it over A_t / cos.
        flux_in = u_light_rgb * u_texel_area_m2;
    } else {
        vec3 to_point = v_pos_world - u_light_pos_world;
        travel = normalize(to_point);
        vec3 local = u_light_basis * to_point;
        vec2 tan_xy = local.xy / local.z;
        // Solid angle of a texel of the perspective map at this tan-plane position.
        float omega = u_texel_tan_size * u_texel_tan_size / pow(1.0 + dot(tan_xy, tan_xy), 1.5);
        flux_in = u_light_rgb * spot_falloff(travel) * omega;
    }
    // Two-sided surfaces: the lit side faces the light. The triangle's own normal says
    // which side that is, and the shading normal is turned to it: a smooth normal near
    // the terminator may face away from the light while its triangle faces it, and
    // turned by its own sign it would send that texel's VPL into the object.
    vec3 g = cross(dFdx(v_pos_world), dFdy(v_pos_world));
    float facing = -dot(g, travel);
    float agree = facing != 0.0 ? sign(dot(n, g)) * sign(facing) : -dot(n, travel);
    if (agree < 0.0) {
        n = -n;
    }
    vec3 albedo = material_albedo(v_uv);
    out_pos_id = vec4(v_pos_world, u_object_id);
    out_normal = vec4(n, 0.0);
    out_flux = vec4(albedo * flux_in, 0.0);
    out_flux_in = vec4(flux_in, 0.0);
}
