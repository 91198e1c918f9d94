// The second surface along each texel's ray from the light: the RSM's first
// surface peeled off (fragments within u_peel_depth of it discarded). For a
// closed blocker it is where the light's ray leaves it, the side nearest the
// receivers it shades: the distance a thick blocker's penumbra grows from
// (shade.frag.glsl's blocker search). No colour: the depth test keeps the nearest.
uniform sampler2D u_front_depth;   // the RSM's depth (window depth), read as a value
uniform float u_peel_depth;        // window depth a second surface lies beyond the first

void main() {
    float front = texelFetch(u_front_depth, ivec2(gl_FragCoord.xy), 0).r;
    if (gl_FragCoord.z <= front + u_peel_depth) discard;
}
