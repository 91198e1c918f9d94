// One light, directional or spot (set by gpu/lightview.py: set_light_uniforms).
uniform int u_light_kind;         // 0 directional, 1 spot
uniform vec3 u_light_dir_world;   // directional: travel direction; spot: beam axis
uniform vec3 u_light_pos_world;   // spot only
uniform vec3 u_light_rgb;         // directional: irradiance W/m^2; spot: intensity W/sr on the axis
uniform float u_cos_inner;        // spot: full intensity inside the inner cone,
uniform float u_cos_outer;        // linear in angle to zero at the outer one
uniform float u_inner_rad;
uniform float u_outer_rad;

// The spot's angular falloff along the unit direction ``travel`` from the light.
float spot_falloff(vec3 travel) {
    float cos_axis = dot(travel, u_light_dir_world);
    float angle = acos(clamp(cos_axis, -1.0, 1.0));
    return cos_axis >= u_cos_inner ? 1.0 :
        (cos_axis <= u_cos_outer ? 0.0 : (u_outer_rad - angle) / (u_outer_rad - u_inner_rad));
}
