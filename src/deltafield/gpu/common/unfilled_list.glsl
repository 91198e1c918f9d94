// The cone gather's list of the pixels its upsampling could not fill
// (gpu/passes/cone_gather.py: UNFILLED_HEADER is its start): the indirect
// dispatch's size in groups of UNFILLED_GROUP_SIZE (counted up as pixels are
// listed, at most MAX_UNFILLED_GROUPS: a dispatch may not ask for more, the
// groups then take several pixels each), the count, and the pixels.
layout(std430, binding = 0) buffer Unfilled {
    uint groups_x, groups_y, groups_z, count;
    uint pixels[];    // x | y << 16
};
