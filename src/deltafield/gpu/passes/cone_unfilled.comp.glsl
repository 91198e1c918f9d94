// The pixels the upsampling could not fill (cone_upsample.frag.glsl listed them:
// no alike gather pixel around, at a thin part of O or an edge), each traced on
// its own cones and added to the direct irradiance and the gather target. In
// the upsampling itself the rarely taken trace cost every pixel on llvmpipe,
// which runs both sides of a branch: 33 of its 44 ms at 640x480.
layout(local_size_x = UNFILLED_GROUP_SIZE) in;
#include "common/cones.glsl"

uniform sampler2D u_pos_id;
uniform sampler2D u_normal;
uniform float u_first_object_id;    // ids from here on are O's
layout(rgba32f, binding = 0) uniform image2D u_irradiance;
layout(rgba32f, binding = 1) uniform image2D u_gather;
// The list, as cone_upsample.frag.glsl wrote it; its first three words are this
// dispatch's size.
#include "common/unfilled_list.glsl"

void main() {
    // One pixel an invocation, or several where the list outgrew MAX_UNFILLED_GROUPS groups.
    for (uint i = gl_GlobalInvocationID.x; i < count; i += gl_NumWorkGroups.x * gl_WorkGroupSize.x) {
        ivec2 st = ivec2(pixels[i] & 0xffffu, pixels[i] >> 16);
        vec4 pos_id = texelFetch(u_pos_id, st, 0);
        vec3 e = cone_delta_irradiance(pos_id.xyz, texelFetch(u_normal, st, 0).xyz, pos_id.w >= u_first_object_id);
        imageStore(u_gather, st, vec4(e, 0.0));
        imageStore(u_irradiance, st, imageLoad(u_irradiance, st) + vec4(e, 0.0));
    }
}
