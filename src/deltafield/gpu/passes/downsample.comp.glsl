// One mip level of a 3D texture from the level above it: the 2x2x2 box
// average, the cells past an odd edge clamped (mirrored by oracle/cones.py:
// mip_chain). Exact and the same on every driver, unlike glGenerateMipmap.
layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;

uniform sampler3D u_source;
uniform int u_source_level;
#if CHANNELS == 1
layout(r32f, binding = 0) uniform writeonly image3D u_target;
#else
layout(rgba32f, binding = 0) uniform writeonly image3D u_target;
#endif

void main() {
    ivec3 cell = ivec3(gl_GlobalInvocationID);
    ivec3 size = imageSize(u_target);
    if (any(greaterThanEqual(cell, size))) return;
    ivec3 last = textureSize(u_source, u_source_level) - 1;
    vec4 sum = vec4(0.0);
    for (int z = 0; z < 2; ++z)
        for (int y = 0; y < 2; ++y)
            for (int x = 0; x < 2; ++x)
                sum += texelFetch(u_source, min(2 * cell + ivec3(x, y, z), last), u_source_level);
    imageStore(u_target, cell, sum / 8.0);
}
