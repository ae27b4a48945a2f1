// Shading normals for scenes with vertex normals: interpolated with the hit's barycentrics
// and turned to face the ray (mirrors `raypack::render::surface`).
@group(0) @binding(4) var<storage, read> materials: array<Material>;
@group(0) @binding(9) var<storage, read> tri_indices: array<u32>;
@group(0) @binding(10) var<storage, read> vertex_normals: array<vec4<f32>>;

fn load_material(i: u32) -> Material {
    return materials[i];
}

fn shading_normal(hit: Hit, ng: vec3<f32>, dir: vec3<f32>) -> vec3<f32> {
    let a = tri_indices[3u * hit.prim];
    let b = tri_indices[3u * hit.prim + 1u];
    let c = tri_indices[3u * hit.prim + 2u];
    let w = 1.0 - hit.u - hit.v;
    let n = vertex_normals[a].xyz * w + vertex_normals[b].xyz * hit.u + vertex_normals[c].xyz * hit.v;
    let len = length(n);
    if !(len > 0.0) {
        return ng;
    }
    let nn = n / len;
    return select(nn, -nn, dot(nn, dir) > 0.0);
}
