// Shading normals for scenes without vertex normals: the geometric normal (nothing extra is
// bound). Materials are always bound (a scene without any has one default material).
@group(0) @binding(4) var<storage, read> materials: array<Material>;

fn load_material(i: u32) -> Material {
    return materials[i];
}

fn shading_normal(hit: Hit, ng: vec3<f32>, dir: vec3<f32>) -> vec3<f32> {
    return ng;
}
