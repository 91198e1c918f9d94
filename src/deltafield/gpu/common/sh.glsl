// Two-band real spherical harmonics: the one convention every pass uses.
// Mirrors deltafield/gpu/sh.py (checked by tests/test_gpu.py).
// Coefficient order in every vec4: (Y0, Yx, Yy, Yz), positive sign, no
// Condon-Shortley phase. An LPV cell stores the intensity (W/sr) of the light
// passing through it as a function of the direction that light travels.

const float SH_PI = 3.14159265358979323846;
const float SH_Y0 = 0.28209479177387814;        // 1 / (2 sqrt(pi))
const float SH_Y1 = 0.48860251190291992;        // sqrt(3 / (4 pi))
const float SH_COS0 = 0.88622692545275801;      // sqrt(pi) / 2: clamped cosine, band 0
const float SH_COS1 = 1.02332670794648848;      // sqrt(pi / 3): clamped cosine, band 1

vec4 sh_basis(vec3 w) { return vec4(SH_Y0, SH_Y1 * w); }

// Coefficients of max(0, n . w).
vec4 sh_clamped_cos(vec3 n) { return vec4(SH_COS0, SH_COS1 * n); }

// A diffuse emitter of flux phi with normal n: I(w) = phi / pi * max(0, n . w).
vec4 sh_diffuse_emitter(float phi, vec3 n) { return (phi / SH_PI) * sh_clamped_cos(n); }

// Light reaching a receiver with normal n travels along -n.
float sh_receive(vec4 intensity, vec3 n) { return dot(intensity, sh_clamped_cos(-n)); }

// Light of flux phi arriving at a surface with normal n (travelling along -n),
// projected so that the surface's own lookup, sh_receive(c, n), returns
// exactly phi: the shortest coefficient vector along the receiving lobe.
vec4 sh_arriving(float phi, vec3 n) {
    vec4 lobe = sh_clamped_cos(-n);
    return (phi / dot(lobe, lobe)) * lobe;
}
