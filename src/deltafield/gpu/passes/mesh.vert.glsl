// Meshes seen from a camera or a light: the G-buffer's and the RSMs' vertex stage.
layout(location = 0) in vec3 in_pos_obj;
layout(location = 1) in vec3 in_normal_obj;
layout(location = 2) in vec2 in_uv;

uniform mat4 u_object_to_world;
uniform mat3 u_normal_to_world;
uniform mat4 u_clip_from_world;   // the camera's or the light's view-projection

out vec3 v_pos_world;
out vec3 v_normal_world;
out vec2 v_uv;

void main() {
    vec4 p = u_object_to_world * vec4(in_pos_obj, 1.0);
    v_pos_world = p.xyz;
    v_normal_world = u_normal_to_world * in_normal_obj;
    v_uv = in_uv;
    gl_Position = u_clip_from_world * p;
}
