#include "common/material.glsl"

in vec3 v_pos_world;
in vec3 v_normal_world;
in vec2 v_uv;

uniform float u_object_id;
uniform vec3 u_camera_centre_world;

layout(location = 0) out vec4 out_pos_id;   // world position, object id (0 = none)
layout(location = 1) out vec4 out_normal;   // world normal, facing the camera
layout(location = 2) out vec4 out_albedo;   // linear RGB, 1 if synthetic

uniform bool u_synthetic;

void main() {
    vec3 n = normalize(v_normal_world);
    // Two-sided: we see the side of the triangle facing us, and the shading normal is
    // turned to that side by the triangle's own normal (a smooth normal near a
    // silhouette may face away while the triangle faces us).
    vec3 to_camera = u_camera_centre_world - v_pos_world;
    vec3 g = cross(dFdx(v_pos_world), dFdy(v_pos_world));
    float facing = dot(g, to_camera);
    float agree = facing != 0.0 ? sign(dot(n, g)) * sign(facing) : dot(n, to_camera);
    if (agree < 0.0) {
        n = -n;
    }
    out_pos_id = vec4(v_pos_world, u_object_id);
    out_normal = vec4(n, 0.0);
    out_albedo = vec4(material_albedo(v_uv), u_synthetic ? 1.0 : 0.0);
}
