// The reduced-resolution gather grid of dvct: one gather pixel per u_scale x
// u_scale G-buffer pixels, standing for the G-buffer pixel at its centre.
uniform int u_scale;                // G-buffer pixels per gather pixel, along each axis
uniform ivec2 u_gbuffer_size;

ivec2 representative(ivec2 gather_px) {
    return min(gather_px * u_scale + u_scale / 2, u_gbuffer_size - 1);
}
