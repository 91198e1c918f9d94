flat in vec4 v_coef_r;
flat in vec4 v_coef_g;
flat in vec4 v_coef_b;
flat in float v_direct;

// 0..2: the whole delta (DLPV); 3..5: its indirect part only (lights O).
// With OBJECT_SPLIT (dvct, VPLs only): 0..2 O's own VPLs, 3..5 the others.
#ifndef OBJECT_SPLIT
#define OBJECT_SPLIT 0
#endif
layout(location = 0) out vec4 out_all_r;
layout(location = 1) out vec4 out_all_g;
layout(location = 2) out vec4 out_all_b;
layout(location = 3) out vec4 out_ind_r;
layout(location = 4) out vec4 out_ind_g;
layout(location = 5) out vec4 out_ind_b;

void main() {
    float all_ = OBJECT_SPLIT != 0 ? v_direct : 1.0;
    out_all_r = all_ * v_coef_r;
    out_all_g = all_ * v_coef_g;
    out_all_b = all_ * v_coef_b;
    float ind = 1.0 - v_direct;
    out_ind_r = ind * v_coef_r;
    out_ind_g = ind * v_coef_g;
    out_ind_b = ind * v_coef_b;
}
