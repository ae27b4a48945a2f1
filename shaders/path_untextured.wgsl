// Materials of a scene without textures: the factors alone (nothing extra is bound). The
// textured scenes' twin is path_texture.wgsl.

fn surface_point(m: Material, prim: u32, b1: f32, b2: f32) -> SurfacePoint {
    return SurfacePoint(m.base_color, m.alpha, m.emission, m.metallic, m.roughness);
}

fn emission_at(m: Material, prim: u32, b1: f32, b2: f32) -> vec3<f32> {
    return m.emission;
}
