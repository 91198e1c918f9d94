// The cones' volumes packed for fewer lookups (cone_pack.py): the band-1
// coefficients of the emission (all the cones read of it, common/cones.glsl)
// and the extinction, three floats and one per texel.
//   real (3 textures):  (r1 r2 r3 sigma_real) (g1 g2 g3 0) (b1 b2 b3 0)
//   delta (5 textures): (dr1 dr2 dr3 dg1) (dg2 dg3 db1 db2) (db3 or1 or2 or3)
//                       (og1 og2 og3 ob1) (ob2 ob3 sigma_object 0)
// d: the delta's emission, o: O's own. Level 0; DownsamplePass makes the mips,
// which, being averages, are the packs of the volumes' own mips. The delta's
// part is read from the injection atlas itself, every frame (no volume between).
layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;

#if PACK_DELTA
#include "common/atlas.glsl"
uniform sampler2D u_delta_r, u_delta_g, u_delta_b;      // atlas triples (gpu/lpv.py: Atlas)
uniform sampler2D u_object_r, u_object_g, u_object_b;
uniform sampler3D u_sigma_object;
layout(rgba32f, binding = 0) uniform writeonly image3D u_pack0;
layout(rgba32f, binding = 1) uniform writeonly image3D u_pack1;
layout(rgba32f, binding = 2) uniform writeonly image3D u_pack2;
layout(rgba32f, binding = 3) uniform writeonly image3D u_pack3;
layout(rgba32f, binding = 4) uniform writeonly image3D u_pack4;
#else
uniform sampler3D u_real_r, u_real_g, u_real_b;
uniform sampler3D u_sigma_real;
layout(rgba32f, binding = 0) uniform writeonly image3D u_pack0;
layout(rgba32f, binding = 1) uniform writeonly image3D u_pack1;
layout(rgba32f, binding = 2) uniform writeonly image3D u_pack2;
#endif

void main() {
    ivec3 cell = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(cell, imageSize(u_pack0)))) return;
#if PACK_DELTA
    int n = imageSize(u_pack0).x;
    ivec2 st = atlas_texel(cell, n);
    vec3 dr = texelFetch(u_delta_r, st, 0).yzw, dg = texelFetch(u_delta_g, st, 0).yzw;
    vec3 db = texelFetch(u_delta_b, st, 0).yzw;
    vec3 o_r = texelFetch(u_object_r, st, 0).yzw, o_g = texelFetch(u_object_g, st, 0).yzw;
    vec3 o_b = texelFetch(u_object_b, st, 0).yzw;
    imageStore(u_pack0, cell, vec4(dr, dg.x));
    imageStore(u_pack1, cell, vec4(dg.yz, db.xy));
    imageStore(u_pack2, cell, vec4(db.z, o_r));
    imageStore(u_pack3, cell, vec4(o_g, o_b.x));
    imageStore(u_pack4, cell, vec4(o_b.yz, texelFetch(u_sigma_object, cell, 0).r, 0.0));
#else
    imageStore(u_pack0, cell, vec4(texelFetch(u_real_r, cell, 0).yzw, texelFetch(u_sigma_real, cell, 0).r));
    imageStore(u_pack1, cell, vec4(texelFetch(u_real_g, cell, 0).yzw, 0.0));
    imageStore(u_pack2, cell, vec4(texelFetch(u_real_b, cell, 0).yzw, 0.0));
#endif
}
