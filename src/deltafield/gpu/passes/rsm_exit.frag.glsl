// The second surface of the same mesh along each texel's ray from the light:
// the RSM's first surface peeled off (fragments within u_peel_depth of it
// discarded), and every other mesh's. For a closed blocker it is where the
// light's ray leaves it, the side nearest the receivers it shades: the distance
// a thick blocker's penumbra grows from (shade.frag.glsl's blocker search).
// Another mesh behind the first surface is no part of that blocker: O behind a
// real wall would set the wall's penumbra in rho's map and not in mu's, a
// delta far from O's shadow. No colour: the depth test keeps the nearest.
uniform sampler2D u_front_depth;   // the RSM's depth (window depth), read as a value
uniform sampler2D u_front_pos_id;  // the RSM's position and object id
uniform float u_peel_depth;        // window depth a second surface lies beyond the first
uniform float u_object_id;

void main() {
    ivec2 st = ivec2(gl_FragCoord.xy);
    float front = texelFetch(u_front_depth, st, 0).r;
    if (gl_FragCoord.z <= front + u_peel_depth || texelFetch(u_front_pos_id, st, 0).w != u_object_id) discard;
}
