// The injection atlas (gpu/lpv.py: Atlas): the volume's z slices tiled in 2D,
// u_atlas_tiles.x slices across, each resolution x resolution texels.
uniform ivec2 u_atlas_tiles;

ivec2 atlas_texel(ivec3 cell, int resolution) {
    return ivec2(cell.z % u_atlas_tiles.x, cell.z / u_atlas_tiles.x) * resolution + cell.xy;
}
