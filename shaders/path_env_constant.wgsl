// The constant environment (`params.env`, no image): what a ray that leaves the scene
// gathers. It is found by BSDF sampling only, so it takes no MIS weight and is never a light
// sample. The image environment's twin is path_env.wgsl.

fn env_miss(dir: vec3<f32>, bsdf_pdf: f32) -> vec3<f32> {
    return params.env;
}

fn sample_env_light(x: vec3<f32>, u: vec2<f32>, select_pdf: f32, light: u32) -> LightSample {
    return no_light();
}
