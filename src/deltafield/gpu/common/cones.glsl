// Delta cone tracing (oracle/cones.py is the reference): at a receiver, a
// fixed set of cones about its normal, each marched once through the volumes
// of rho (the real scene's emission plus the delta's; extinction of the real
// scene and O) and of mu (the real scene alone), and ended on the environment. Real receivers get
// E_rho - E_mu, O's receivers E_rho (O's cells left out of their own cones).
// Included by cone_gather.frag.glsl and cone_upsample.frag.glsl.
#include "common/sh.glsl"
#include "common/volume.glsl"

const int MAX_CONES = 64;
const float T_MIN = 0.01;

// The volumes, packed (gpu/passes/cone_pack.comp.glsl has the layout), mip chains:
// the real scene's band-1 emission (intensity per cell) and extinction (1/m);
// the delta's VPLs but O's own, O's own VPLs, and O's opacity (extinction, or
// coverage with OBJECT_COVERAGE).
uniform sampler3D u_real_pack0, u_real_pack1, u_real_pack2;
uniform sampler3D u_delta_pack0, u_delta_pack1, u_delta_pack2, u_delta_pack3, u_delta_pack4;
// 0: the emission is taken as black and only the extinction read (the surfels,
// which only the environment lights: surfel_light.frag.glsl).
#ifndef CONE_EMISSION
#define CONE_EMISSION 1
#endif
uniform sampler2D u_environment;    // radiance at infinity, prefiltered to the cones' aperture,
                                    // world lat-long (scene/environment.py); black without one
uniform int u_cone_count;
uniform vec4 u_cones[MAX_CONES];    // local direction (about +z), weight
uniform float u_cone_solid_angle;
uniform float u_start_cells;

// A cone from a receiver outside the volume starts this far (cells) past where it
// enters, so that its first sample is inside (oracle/cones.py: ENTRY_CELLS).
const float ENTRY_CELLS = 1e-3;

// (t_in, t_out) in cells where the ray o + t d crosses the volume's box [0, n)^3
// (oracle/cones.py: box_entry); t_in > t_out where it misses.
vec2 box_entry(vec3 o, vec3 d, float n) {
    vec3 d_safe = mix(d, mix(vec3(1e-12), vec3(-1e-12), lessThan(d, vec3(0.0))), lessThan(abs(d), vec3(1e-12)));
    vec3 a = -o / d_safe;
    vec3 b = (vec3(n) - o) / d_safe;
    vec3 lo = min(a, b), hi = max(a, b);
    return vec2(max(max(lo.x, lo.y), lo.z), min(min(hi.x, hi.y), hi.z));
}

mat3 tangent_frame(vec3 n) {
    vec3 helper = abs(n.y) < 0.9 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
    vec3 t = normalize(cross(helper, n));
    return mat3(t, cross(n, t), n);   // columns: local x, y, z in world space
}

// What a cone sees of the environment along d (scene/environment.py's grid:
// u = phi / 2 pi, v = theta / pi; columns wrap).
vec3 environment_radiance(vec3 d) {
    const float PI = 3.14159265358979;
    float phi = atan(d.x, -d.z);
    phi = phi < 0.0 ? phi + 2.0 * PI : phi;
    float theta = acos(clamp(d.y, -1.0, 1.0));
    return textureLod(u_environment, vec2(phi / (2.0 * PI), theta / PI), 0.0).rgb;
}

// The band-1 coefficients of R, G and B along ``toward``, over SH_COS1: with
// max(0, .) the intensity of a cell's emitters as one clamped-cosine lobe
// (oracle/cones.py: lobe_intensity). The two-band evaluation would send light
// along the surface and behind it.
vec3 lobe(vec3 r, vec3 g, vec3 b, vec3 toward) {
    return vec3(dot(r, toward), dot(g, toward), dot(b, toward)) / SH_COS1;
}

// O's own emission along ``toward``, from delta packs 2 to 4 (cone_pack.comp.glsl's layout).
vec3 own_lobe(vec4 p2, vec4 p3, vec4 p4, vec3 toward) {
    return lobe(p2.yzw, p3.xyz, vec3(p3.w, p4.xy), toward);
}

// Irradiance at a receiver (x, n) in rho and in mu: the emission volumes' light
// and the environment's, through the extinction of each (O's cells left out on
// O's own receivers).
void cone_trace_pair(vec3 x, vec3 n, bool object_receiver, out vec3 e_rho, out vec3 e_mu) {
    float s = u_cell_size_m;
    float n_cells = float(u_lpv_resolution);
    float inv_volume = 1.0 / (s * s * s);
    float sqrt_omega = sqrt(u_cone_solid_angle);
    float top_lod = float(textureQueryLevels(u_real_pack0) - 1);
    vec3 origin_cell = volume_cell_coord(x);
    mat3 frame = tangent_frame(n);
    e_rho = vec3(0.0);
    e_mu = vec3(0.0);
    for (int k = 0; k < u_cone_count; ++k) {
        vec3 d = frame * u_cones[k].xyz;
        vec3 toward = -d;
        vec3 l_rho = vec3(0.0), l_mu = vec3(0.0);
        // The real scene's transmittance (both traces) and O's (rho's): the cone
        // ends at the first real surface, where t_real falls below T_MIN.
        float t_real = 1.0, t_object = 1.0;
        // A receiver outside the volume starts where its cone enters it (or not at all).
        vec2 span = box_entry(origin_cell, d, n_cells);
        bool enters = span.x < span.y;
        float t = max(u_start_cells, span.x + ENTRY_CELLS) * s;
#if CONE_EMISSION
        // O's own light from nearer than the cones start, one cell a step (the
        // start keeps a receiver from reading its own surface, which O's cells
        // never are): the near side of O's bounce, strongest at its foot.
        if (!object_receiver && span.x < 0.0) {
            for (float t_near = 1.0; t_near < u_start_cells - 0.5; t_near += 1.0) {
                vec3 uvw = (origin_cell + t_near * d) / n_cells;
                if (any(lessThan(uvw, vec3(0.0))) || any(greaterThanEqual(uvw, vec3(1.0)))) break;
                vec4 p2 = textureLod(u_delta_pack2, uvw, 0.0), p3 = textureLod(u_delta_pack3, uvw, 0.0);
                vec4 p4 = textureLod(u_delta_pack4, uvw, 0.0);
                l_rho += max(own_lobe(p2, p3, p4, toward), vec3(0.0)) * inv_volume * s;
            }
        }
#endif
        while (enters && t_real >= T_MIN) {
            vec3 cell = origin_cell + (t / s) * d;
            if (any(lessThan(cell, vec3(0.0))) || any(greaterThanEqual(cell, vec3(n_cells)))) break;
            // The whole mip level nearest the footprint, and a step of its cell
            // (oracle/cones.py: cone_level). Past the coarsest level its cell is
            // a share of the footprint: what it emits spreads, what it closes
            // shrinks, by that share.
            float lod = floor(log2(max(t * sqrt_omega, s) / s) + 0.5);
            float share = 1.0;
            if (lod > top_lod) { share = exp2(2.0 * (top_lod - lod)); lod = top_lod; }
            float dt = s * exp2(lod);
            vec3 uvw = cell / n_cells;
            vec4 r0 = textureLod(u_real_pack0, uvw, lod);
            float sigma_real = share * r0.w;
#if CONE_EMISSION
            vec3 real = share * lobe(r0.xyz, textureLod(u_real_pack1, uvw, lod).xyz,
                                     textureLod(u_real_pack2, uvw, lod).xyz, toward);
            vec4 p0 = textureLod(u_delta_pack0, uvw, lod), p1 = textureLod(u_delta_pack1, uvw, lod);
            vec4 p2 = textureLod(u_delta_pack2, uvw, lod), p3 = textureLod(u_delta_pack3, uvw, lod);
            vec4 p4 = textureLod(u_delta_pack4, uvw, lod);
            vec3 delta = share * lobe(p0.xyz, vec3(p0.w, p1.xy), vec3(p1.zw, p2.x), toward);
            vec3 own = share * own_lobe(p2, p3, p4, toward);
            float sigma_object = object_receiver ? 0.0 : share * p4.z;
#else
            vec3 real = vec3(0.0), delta = vec3(0.0), own = vec3(0.0);
            float sigma_object = object_receiver ? 0.0 : share * textureLod(u_delta_pack4, uvw, lod).z;
#endif
            // Real light counts in full up to the surface that ends the cone: a
            // voxelized surface's emission shares its cells with its extinction,
            // which the filtering would put in front of it (oracle/cones.py).
            // Only O's cells dim it, in rho; O's own light leaves O outwards and
            // they do not dim that.
            l_rho += t_object * max(real + delta, vec3(0.0)) * inv_volume * dt + max(own, vec3(0.0)) * inv_volume * dt;
            l_mu += max(real, vec3(0.0)) * inv_volume * dt;
            t_real *= exp(-sigma_real * dt);
#if OBJECT_COVERAGE
            // u_sigma_object holds O's coverage: the share of a footprint it closes.
            t_object *= 1.0 - sigma_object;
#else
            t_object *= exp(-sigma_object * dt);
#endif
            t += dt;
        }
        // Past the volume the environment: what each trace lets through of it
        // (O's shadow of the sky is the difference).
        vec3 sky = environment_radiance(d);
        l_rho += t_real * t_object * sky;
        l_mu += t_real * sky;
        e_rho += u_cones[k].w * l_rho;
        e_mu += u_cones[k].w * l_mu;
    }
}

// The delta's indirect irradiance at a receiver (x, n): E_rho - E_mu on real
// surfaces, E_rho on O's.
vec3 cone_delta_irradiance(vec3 x, vec3 n, bool object_receiver) {
    vec3 e_rho, e_mu;
    cone_trace_pair(x, n, object_receiver, e_rho, e_mu);
    return object_receiver ? e_rho : e_rho - e_mu;
}
