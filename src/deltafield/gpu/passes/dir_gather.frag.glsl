// Differential Instant Radiosity: per-pixel gather of virtual point lights.
//
// Real-surface pixels sum the delta set (VPLs of rho's RSM texels with +flux,
// of mu's with -flux, only where the two differ); pixels of O sum the object
// set (VPLs of the whole RSM of rho, all positive) for O's indirect light.
// Without DIR_VISIBILITY, VPL visibility is ignored (no shadow maps per VPL).
//
// A VPL of flux phi (signed, RGB), normal n_s and area A emits the intensity
// I(w) = phi / pi * max(0, n_s . w) (docs/design.md section 3). At a receiver at
// distance r with normal n_r:
//     E = I(w) * max(0, n_r . -w) / (r^2 + A / pi)
// The A / pi is the clamp against the 1 / r^2 singularity: it is the on-axis
// irradiance of a Lambertian disk of area A with the VPL's flux, so it equals
// the point light for r >> sqrt(A) and the disk's exitance phi / A at r = 0.
//
// With DIR_VISIBILITY (dir_visibility = "object", methods/dir.py) the light of
// a VPL marked tested (the normal's w: 1; the real surfaces' VPLs of rho) is
// weighted by T, its transmittance through O along the segment to the receiver
// (dir_visibility.glsl); mu's VPLs (mu has no O) and O's own are not tested.
// Real receivers also sum the blocked set (mu's VPLs on real surfaces lit in
// both) with weight T - 1: the bounce O blocks between real surfaces.
#include "common/sh.glsl"

uniform sampler2D u_pos_id;
uniform sampler2D u_normal;
uniform sampler2D u_albedo;         // a > 0.5: a pixel of O
uniform int u_delta_count;          // VPLs [0, u_delta_count): the delta set
uniform int u_blocked_count;        // [u_delta_count, + u_blocked_count): the blocked set (0 without visibility)
uniform int u_object_count;         // then u_object_count: the object set

// Per VPL three vec4: (position, area), (normal, tested), (flux, 0).
layout(std430, binding = 0) readonly buffer VPLs { vec4 vpl[]; };

layout(location = 0) out vec4 out_direct;   // added to the direct irradiance (blend ONE, ONE)
layout(location = 1) out vec4 out_gather;   // the gathered irradiance alone (cleared target)

#if DIR_VISIBILITY
#include "passes/dir_visibility.glsl"
#endif

// Unoccluded irradiance of VPL k at the receiver (p, n).
vec3 vpl_irradiance(int k, vec3 p, vec3 n) {
    vec4 pos_area = vpl[3 * k];
    vec3 n_s = vpl[3 * k + 1].xyz;
    vec3 flux = vpl[3 * k + 2].rgb;
    vec3 d = p - pos_area.xyz;
    float r2 = dot(d, d);
    vec3 w = d * inversesqrt(max(r2, 1e-30));
    float geometry = max(dot(n_s, w), 0.0) * max(-dot(n, w), 0.0);
    return flux * (geometry / (SH_PI * r2 + pos_area.w));
}

void main() {
    ivec2 st = ivec2(gl_FragCoord.xy);
    vec4 pos_id = texelFetch(u_pos_id, st, 0);
    if (pos_id.w == 0.0) {
        out_direct = vec4(0.0);
        out_gather = vec4(0.0);
        return;
    }
    vec3 p = pos_id.xyz;
    vec3 n = texelFetch(u_normal, st, 0).xyz;
    bool synthetic = texelFetch(u_albedo, st, 0).a > 0.5;
    int object_first = u_delta_count + u_blocked_count;
    int first = synthetic ? object_first : 0;
    int last = synthetic ? object_first + u_object_count : u_delta_count;
    vec3 e = vec3(0.0);
    for (int k = first; k < last; ++k) {
#if DIR_VISIBILITY
        vec3 unoccluded = vpl_irradiance(k, p, n);
        // A VPL that adds nothing here is not marched.
        if (unoccluded != vec3(0.0)) e += unoccluded * vpl_transmittance(k, p, synthetic);
#else
        e += vpl_irradiance(k, p, n);
#endif
    }
#if DIR_VISIBILITY
    if (!synthetic) {
        for (int k = u_delta_count; k < object_first; ++k) {
            // Not marched where it adds nothing (e.g. a VPL in the receiver's own
            // plane); T == 1 exactly where the segment misses O's box.
            vec3 unoccluded = vpl_irradiance(k, p, n);
            if (unoccluded != vec3(0.0)) e += unoccluded * (vpl_transmittance(k, p, false) - 1.0);
        }
    }
#endif
    out_direct = vec4(e, 0.0);
    out_gather = vec4(e, 0.0);
}
