// The cone gather at a reduced resolution (u_scale > 1) as a compute pass: the
// same gather as cone_gather.frag.glsl, one invocation per gather pixel. A small
// target drawn by llvmpipe's rasteriser falls into few of its 64-pixel tiles,
// shared unevenly between its threads; work groups are shared evenly.
layout(local_size_x = 8, local_size_y = 8) in;
#include "common/cones.glsl"
#include "common/gather_grid.glsl"

uniform sampler2D u_pos_id;
uniform sampler2D u_normal;
uniform float u_first_object_id;    // ids from here on are O's
layout(rgba32f, binding = 0) uniform writeonly image2D u_low;

void main() {
    ivec2 g = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(g, imageSize(u_low)))) return;
    ivec2 st = representative(g);
    vec4 pos_id = texelFetch(u_pos_id, st, 0);
    vec3 e = vec3(0.0);
    if (pos_id.w != 0.0)
        e = cone_delta_irradiance(pos_id.xyz, texelFetch(u_normal, st, 0).xyz, pos_id.w >= u_first_object_id);
    imageStore(u_low, g, vec4(e, 0.0));
}
