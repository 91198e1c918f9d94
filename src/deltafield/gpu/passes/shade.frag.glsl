// Direct irradiance (W/m^2) from one light at every G-buffer pixel, with the
// light's shadow map; summed over lights by additive blending. SHADE_PAIR: with
// rho's map and mu's at once, into two targets (the receiver, its light and
// its place in the map are the same for both; two passes paid for them twice).
#include "common/light.glsl"
#ifndef SHADE_PAIR
#define SHADE_PAIR 0
#endif
uniform sampler2D u_pos_id;
uniform sampler2D u_normal;
uniform sampler2DShadow u_shadow_map;
#if SHADE_PAIR
uniform sampler2DShadow u_shadow_map_mu;
#endif
uniform mat4 u_light_view_proj;
uniform float u_normal_offset_m;        // move the lookup off the surface against acne,
uniform float u_normal_offset_slope_m;  // plus this much times (1 - cos) towards grazing light
// Depth bias in metres along the ray to the light, not in depth-buffer units: a
// spot's perspective depth is so non-linear (near plane 1/1000 of far) that a
// constant bias there spans centimetres and erases contact shadows.
uniform float u_depth_bias_m;
// Soft light (a directional light of angular radius a; docs/radiometry.md): the
// map without comparison for the blocker search, and the map's geometry. A
// variant of its own (SOFT_SHADOWS): compiled in, the soft path's loops tripled
// the hard test's cost on llvmpipe even where a uniform skipped them.
#ifndef SOFT_SHADOWS
#define SOFT_SHADOWS 0
#endif
#if SOFT_SHADOWS
uniform sampler2D u_depth_raw;
uniform sampler2D u_exit_raw;    // the second surface's depth (rsm_exit.frag.glsl)
#if SHADE_PAIR
uniform sampler2D u_depth_raw_mu;
uniform sampler2D u_exit_raw_mu;
#endif
uniform float u_tan_radius;      // tan a
uniform float u_depth_span_m;    // metres per unit of window depth
uniform float u_map_size_m;      // the map's edge in metres
uniform mat3 u_light_basis;      // rows: right, up, forward (travel) of the light's map
#if SHADE_PAIR
// O's footprint in the map (window xy: min, max; empty without O): rho's maps
// are mu's outside it, the texels O covers. And the window depth of O's point
// nearest the light.
uniform vec4 u_object_rect;
uniform float u_object_depth;
#endif

const int BLOCKER_TAPS = 16;
const int FILTER_TAPS = 32;
#endif
// The blocker search reaches at most this share of the map's edge (its 16 taps
// would step over thin blockers farther out).
const float MAX_SEARCH_SHARE = 0.125;

layout(location = 0) out vec4 out_irradiance;
#if SHADE_PAIR
layout(location = 1) out vec4 out_irradiance_mu;
#endif

#if SOFT_SHADOWS
// The pixel's turn of the tap pattern (radians): a fixed hash of its position
// on screen, spread evenly over neighbouring pixels. Set once in main().
float pixel_turn = 0.0;

float pixel_angle(vec2 frag) {
    return 6.28318531 * fract(52.9829189 * fract(dot(frag, vec2(0.06711056, 0.00583715))));
}

// Tap i of count on the unit disc: a golden-angle spiral, turned by the pixel's
// own angle (pixel_turn). One pattern for every pixel puts shifted copies of a
// blocker's outline into the penumbra, one per tap (contours that follow the
// blocker's shape); turned per pixel, they become fine grain. The same every
// frame and every run.
vec2 disc_tap(int i, int count) {
    float r = sqrt((float(i) + 0.5) / float(count));
    float a = float(i) * 2.39996323 + pixel_turn;
    return r * vec2(cos(a), sin(a));
}

// Percentage-closer soft shadow of a disc light: the blockers' mean distance
// over the disc of map that can hold them sets the penumbra, d tan a, and the
// comparisons are averaged over a disc that wide. Each tap compares against the
// receiver's own plane there (its depth slope from the normal), so a tilted
// receiver does not shadow itself across a wide kernel.

// A blocker's distance: the middle of its first surface and its exit (the
// second surface, rsm_exit.frag.glsl) where that lies in front of the
// receiver, else its first surface. A thick blocker's first surface faces the
// light, its thickness farther from the receiver than the outline that casts
// the penumbra: grown from it, the desk mug's core 11 cm behind took 0.47 of the
// lit level where the disc ray-cast takes 0.31. Its exit, the nearest side, suits a
// tall box's top edge and is too near for a sphere's outline, which lies between
// the two: the middle is the one that measured close on both (docs/radiometry.md,
// "Soft lights").
const float EXIT_WEIGHT = 0.5;

float blocker_depth(sampler2D exit_raw, vec2 uv, float depth, float plane) {
    float exit_depth = textureLod(exit_raw, uv, 0.0).r;
    return exit_depth < plane ? mix(depth, exit_depth, EXIT_WEIGHT) : depth;
}

// The receiver's depth slope across the map (metres of depth per metre), from its normal.
vec2 depth_slope(vec3 n) {
    vec3 n_light = u_light_basis * n;
    return -n_light.xy / min(n_light.z, -0.1);
}

// The blockers' (count, summed window depth) over the disc of map that can hold them.
vec2 blocker_search(vec3 coord, vec2 slope, sampler2D depth_raw, sampler2D exit_raw) {
    // A blocker at depth d (metres in front of the receiver) shades within d tan a of it.
    float search_m = min(coord.z * u_depth_span_m * u_tan_radius, MAX_SEARCH_SHARE * u_map_size_m);
    // The receiver's own texel first: a receiver the plain test finds shadowed has
    // a blocker, even where the disc's taps all miss a thin one.
    float centre = textureLod(depth_raw, coord.xy, 0.0).r;
    bool blocked = centre < coord.z;
    float blocker_sum = blocked ? blocker_depth(exit_raw, coord.xy, centre, coord.z) : 0.0;
    int blockers = blocked ? 1 : 0;
    for (int i = 0; i < BLOCKER_TAPS; ++i) {
        vec2 offset_m = search_m * disc_tap(i, BLOCKER_TAPS);
        float plane = coord.z + dot(slope, offset_m) / u_depth_span_m;
        vec2 uv = coord.xy + offset_m / u_map_size_m;
        float depth = textureLod(depth_raw, uv, 0.0).r;
        if (depth < plane) { blocker_sum += blocker_depth(exit_raw, uv, depth, plane); ++blockers; }
    }
    return vec2(float(blockers), blocker_sum);
}

// The comparisons averaged over the penumbra the blockers (count, depth sum) set.
float filtered_visibility(vec3 coord, vec2 slope, vec2 blockers_found, sampler2DShadow shadow_map) {
    float blockers = blockers_found.x, blocker_sum = blockers_found.y;
    float texel_m = u_map_size_m / float(textureSize(shadow_map, 0).x);
    if (blockers == 0.0) return texture(shadow_map, coord);
    float distance_m = max(coord.z - blocker_sum / blockers, 0.0) * u_depth_span_m;
    float radius_m = distance_m * u_tan_radius;
    if (radius_m < 0.5 * texel_m) return texture(shadow_map, coord);
    float lit = 0.0;
    for (int i = 0; i < FILTER_TAPS; ++i) {
        vec2 offset_m = radius_m * disc_tap(i, FILTER_TAPS);
        float plane = coord.z + dot(slope, offset_m) / u_depth_span_m;
        lit += texture(shadow_map, vec3(coord.xy + offset_m / u_map_size_m, plane));
    }
    return lit / float(FILTER_TAPS);
}

float soft_visibility(vec3 coord, vec3 n, sampler2D depth_raw, sampler2D exit_raw, sampler2DShadow shadow_map) {
    vec2 slope = depth_slope(n);
    return filtered_visibility(coord, slope, blocker_search(coord, slope, depth_raw, exit_raw), shadow_map);
}

#endif

// Where the receiver's shadow test reads the map (window coordinates); false
// outside the map, which is unshadowed.
bool map_coord(vec3 pos_world, vec3 n, vec3 towards_light, float cos_in, out vec3 coord) {
    float offset_m = u_normal_offset_m + u_normal_offset_slope_m * (1.0 - cos_in);
    vec3 lookup = pos_world + n * offset_m + towards_light * u_depth_bias_m;
    vec4 clip = u_light_view_proj * vec4(lookup, 1.0);
    vec3 ndc = clip.xyz / clip.w;
    coord = ndc * 0.5 + 0.5;
    return !any(greaterThan(abs(ndc.xy), vec2(1.0)));
}

#if SOFT_SHADOWS
#define VISIBILITY(inside, coord, n, map, raw, exit_raw) ((inside) ? soft_visibility(coord, n, raw, exit_raw, map) : 1.0)
#else
#define VISIBILITY(inside, coord, n, map, raw, exit_raw) ((inside) ? texture(map, coord) : 1.0)
#endif

void main() {
    ivec2 st = ivec2(gl_FragCoord.xy);
#if SOFT_SHADOWS
    pixel_turn = pixel_angle(floor(gl_FragCoord.xy));
#endif
    out_irradiance = vec4(0.0);
#if SHADE_PAIR
    out_irradiance_mu = vec4(0.0);
#endif
    vec4 pos_id = texelFetch(u_pos_id, st, 0);
    if (pos_id.w == 0.0) return;
    vec3 p = pos_id.xyz;
    vec3 n = texelFetch(u_normal, st, 0).xyz;
    vec3 e;
    vec3 towards_light;
    if (u_light_kind == 0) {
        towards_light = -u_light_dir_world;
        e = u_light_rgb;
    } else {
        vec3 d = p - u_light_pos_world;
        float r2 = dot(d, d);
        vec3 travel = d / sqrt(r2);
        towards_light = -travel;
        e = u_light_rgb * spot_falloff(travel) / r2;
    }
    float cos_in = dot(n, towards_light);
    if (cos_in <= 0.0) return;
    vec3 coord;
    bool inside = map_coord(p, n, towards_light, cos_in, coord);
#if SHADE_PAIR && SOFT_SHADOWS
    // O can shade a receiver only through the cone from it to the disc: nearer
    // the light than all of O the cone never reaches O, and beyond it the cone
    // is (depth below O's nearest point) tan a wide where O begins. Outside it
    // (two texels more, for the lookup's offsets) rho's and mu's visibility are
    // one and the same, and the receiver takes the plain test in both: their
    // difference, all the composite reads of a real receiver, is zero as the
    // disc's is; only a real shadow's penumbra there is crisp in the two
    // targets. (Measured from the map's near plane, as the blocker search is,
    // the search would let O's far texels move a real penumbra in rho alone.)
    // O's own pixels lie in its footprint, their lookups at most 3.5 texels
    // nearer the light than their surface (map_coord). shade.py draws this
    // variant only within the screen box of the receivers it can change.
    float visibility = 1.0, visibility_mu = 1.0;
    if (inside) {
        float texel = 1.0 / float(textureSize(u_shadow_map, 0).x);
        float texel_depth = u_map_size_m * texel / u_depth_span_m;
        float reach = max(coord.z - u_object_depth, 0.0) * u_depth_span_m * u_tan_radius / u_map_size_m
                      + 2.0 * texel;
        vec2 gap = max(u_object_rect.xy - coord.xy, coord.xy - u_object_rect.zw);
        if (max(gap.x, gap.y) > reach || coord.z < u_object_depth - 4.0 * texel_depth) {
            visibility = texture(u_shadow_map, coord);
            visibility_mu = visibility;
        } else {
            // mu's map is rho's without O: its depths are never nearer, so where
            // rho's search finds no blocker mu's finds none either and both take
            // the plain test; only receivers near a blocker search mu's map as well.
            vec2 slope = depth_slope(n);
            vec2 found = blocker_search(coord, slope, u_depth_raw, u_exit_raw);
            visibility = filtered_visibility(coord, slope, found, u_shadow_map);
            visibility_mu = found.x == 0.0 ? texture(u_shadow_map_mu, coord)
                                           : filtered_visibility(coord, slope, blocker_search(coord, slope, u_depth_raw_mu, u_exit_raw_mu),
                                                                 u_shadow_map_mu);
        }
    }
    out_irradiance = vec4(e * cos_in * visibility, 0.0);
    out_irradiance_mu = vec4(e * cos_in * visibility_mu, 0.0);
#else
    out_irradiance = vec4(e * cos_in * VISIBILITY(inside, coord, n, u_shadow_map, u_depth_raw, u_exit_raw), 0.0);
#if SHADE_PAIR
    out_irradiance_mu = vec4(e * cos_in * VISIBILITY(inside, coord, n, u_shadow_map_mu, u_depth_raw_mu, u_exit_raw_mu), 0.0);
#endif
#endif
}
