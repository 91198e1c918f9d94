// Atlas (z slices tiled in 2D) -> one field of a volume set: the injected field
// becomes both the first propagation source and the start of the accumulation.
layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;
#include "common/atlas.glsl"

uniform sampler2D u_atlas_r;
uniform sampler2D u_atlas_g;
uniform sampler2D u_atlas_b;
uniform int u_lpv_resolution;
uniform int u_volume;
uniform int u_volume_count;

layout(std430, binding = 0) writeonly buffer Injected { vec4 injected[]; };
layout(std430, binding = 1) writeonly buffer Accum { vec4 accum[]; };

void main() {
    ivec3 cell = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(cell, ivec3(u_lpv_resolution)))) return;
    ivec2 st = atlas_texel(cell, u_lpv_resolution);
    int n = u_lpv_resolution;
    int base = ((((cell.z * n + cell.y) * n + cell.x) * u_volume_count) + u_volume) * 3;
    vec4 rgb[3] = vec4[3](texelFetch(u_atlas_r, st, 0), texelFetch(u_atlas_g, st, 0), texelFetch(u_atlas_b, st, 0));
    for (int ch = 0; ch < 3; ++ch) {
        injected[base + ch] = rgb[ch];
        accum[base + ch] = rgb[ch];
    }
}
