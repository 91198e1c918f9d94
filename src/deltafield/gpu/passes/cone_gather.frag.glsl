// The cone gather at every gather pixel (common/cones.glsl). At full
// resolution added to the direct-irradiance target (location 0) and alone
// (location 1); at a reduced one (u_scale > 1) into its own target, which
// cone_upsample.frag.glsl brings to the G-buffer's pixels.
#include "common/cones.glsl"
#include "common/gather_grid.glsl"

uniform sampler2D u_pos_id;
uniform sampler2D u_normal;
uniform float u_first_object_id;    // ids from here on are O's

layout(location = 0) out vec4 out_irradiance;
layout(location = 1) out vec4 out_gather;

void main() {
    ivec2 st = representative(ivec2(gl_FragCoord.xy));
    vec4 pos_id = texelFetch(u_pos_id, st, 0);
    if (pos_id.w == 0.0) { out_irradiance = vec4(0.0); out_gather = vec4(0.0); return; }
    vec3 e = cone_delta_irradiance(pos_id.xyz, texelFetch(u_normal, st, 0).xyz, pos_id.w >= u_first_object_id);
    out_irradiance = vec4(e, 0.0);
    out_gather = vec4(e, 0.0);
}
