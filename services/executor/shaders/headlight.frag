#version 330 core
// The replay's fragment shader, in place of pyrender's physically based one (a third of a frame's time on a
// software rasteriser): the vertex colour lit by ambient light plus a light at the camera (Lambert, two-sided).

in vec3 frag_position;
#ifdef NORMAL_LOC
in vec3 frag_normal;
#endif
#ifdef COLOR_0_LOC
in vec4 color_multiplier;
#endif

uniform vec3 cam_pos;
uniform vec3 ambient_light;

out vec4 frag_color;

void main()
{
    vec4 colour = vec4(1.0);
#ifdef COLOR_0_LOC
    colour = color_multiplier;
#endif
    float lambert = 1.0;
#ifdef NORMAL_LOC
    lambert = abs(dot(normalize(frag_normal), normalize(cam_pos - frag_position)));
#endif
    frag_color = vec4(colour.rgb * (ambient_light + (vec3(1.0) - ambient_light) * lambert), colour.a);
}
