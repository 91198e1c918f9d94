// Direct irradiance (W/m^2) from one light at every G-buffer pixel, with the
// light's shadow map; summed over lights by additive blending.
#include "common/light.glsl"
uniform sampler2D u_pos_id;
uniform sampler2D u_normal;
uniform sampler2DShadow u_shadow_map;
uniform mat4 u_light_view_proj;
uniform float u_normal_offset_m;        // move the lookup off the surface against acne,
uniform float u_normal_offset_slope_m;  // plus this much times (1 - cos) towards grazing light
// Depth bias in metres along the ray to the light, not in depth-buffer units: a
// spot's perspective depth is so non-linear (near plane 1/1000 of far) that a
// constant bias there spans centimetres and erases contact shadows.
uniform float u_depth_bias_m;

layout(location = 0) out vec4 out_irradiance;

float visibility(vec3 pos_world, vec3 n, vec3 towards_light, float cos_in) {
    float offset_m = u_normal_offset_m + u_normal_offset_slope_m * (1.0 - cos_in);
    vec3 lookup = pos_world + n * offset_m + towards_light * u_depth_bias_m;
    vec4 clip = u_light_view_proj * vec4(lookup, 1.0);
    vec3 ndc = clip.xyz / clip.w;
    if (any(greaterThan(abs(ndc.xy), vec2(1.0)))) return 1.0;   // outside the map: unshadowed
    vec3 coord = ndc * 0.5 + 0.5;
    return texture(u_shadow_map, coord);
}

void main() {
    ivec2 st = ivec2(gl_FragCoord.xy);
    vec4 pos_id = texelFetch(u_pos_id, st, 0);
    if (pos_id.w == 0.0) { out_irradiance = vec4(0.0); return; }
    vec3 p = pos_id.xyz;
    vec3 n = texelFetch(u_normal, st, 0).xyz;
    vec3 e;
    vec3 towards_light;
    if (u_light_kind == 0) {
        towards_light = -u_light_dir_world;
        e = u_light_rgb;
    } else {
        vec3 d = p - u_light_pos_world;
        float r2 = dot(d, d);
        vec3 travel = d / sqrt(r2);
        towards_light = -travel;
        e = u_light_rgb * spot_falloff(travel) / r2;
    }
    float cos_in = dot(n, towards_light);
    if (cos_in <= 0.0) { out_irradiance = vec4(0.0); return; }
    out_irradiance = vec4(e * cos_in * visibility(p, n, towards_light, cos_in), 0.0);
}
