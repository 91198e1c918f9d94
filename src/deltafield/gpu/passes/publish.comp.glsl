// Accumulated fields (storage buffer) -> 3D textures, for trilinear lookups.
layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;
#include "common/atlas.glsl"

uniform int u_lpv_resolution;
uniform int u_volume;
uniform int u_volume_count;

layout(std430, binding = 0) readonly buffer Accum { vec4 accum[]; };
layout(rgba32f, binding = 0) uniform writeonly image3D u_r;
layout(rgba32f, binding = 1) uniform writeonly image3D u_g;
layout(rgba32f, binding = 2) uniform writeonly image3D u_b;

// Light that enters the field without being propagated (the direct delta): the
// difference of two atlas triples (everything minus what propagated).
uniform bool u_add_unpropagated;
uniform sampler2D u_all_r, u_all_g, u_all_b;
uniform sampler2D u_moving_r, u_moving_g, u_moving_b;

void main() {
    ivec3 cell = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(cell, ivec3(u_lpv_resolution)))) return;
    int n = u_lpv_resolution;
    int base = ((((cell.z * n + cell.y) * n + cell.x) * u_volume_count) + u_volume) * 3;
    vec4 r = accum[base], g = accum[base + 1], b = accum[base + 2];
    if (u_add_unpropagated) {
        ivec2 st = atlas_texel(cell, u_lpv_resolution);
        r += texelFetch(u_all_r, st, 0) - texelFetch(u_moving_r, st, 0);
        g += texelFetch(u_all_g, st, 0) - texelFetch(u_moving_g, st, 0);
        b += texelFetch(u_all_b, st, 0) - texelFetch(u_moving_b, st, 0);
    }
    imageStore(u_r, cell, r);
    imageStore(u_g, cell, g);
    imageStore(u_b, cell, b);
}
