// Materials of a textured scene: the factors times the textures at the hit's UV
// (texture_bilinear.wgsl, composed after this module, filters). Twin:
// `raypack::path::material::eval`.

@group(0) @binding(13) var<storage, read> tri_uvs: array<f32>;
@group(0) @binding(14) var<storage, read> tex_data: array<u32>;

const NO_TEXTURE: u32 = 0xffffffffu;

fn tri_uv(prim: u32, b1: f32, b2: f32) -> vec2<f32> {
    let k = 6u * prim;
    let a = vec2<f32>(tri_uvs[k], tri_uvs[k + 1u]);
    let b = vec2<f32>(tri_uvs[k + 2u], tri_uvs[k + 3u]);
    let c = vec2<f32>(tri_uvs[k + 4u], tri_uvs[k + 5u]);
    return a * (1.0 - b1 - b2) + b * b1 + c * b2;
}

fn sample_texture(slot: u32, uv_in: vec2<f32>, srgb: bool) -> vec4<f32> {
    if slot == NO_TEXTURE {
        return vec4<f32>(1.0);
    }
    return texture_bilinear(slot, uv_in, srgb);
}

fn surface_point(m: Material, prim: u32, b1: f32, b2: f32) -> SurfacePoint {
    let uv = tri_uv(prim, b1, b2);
    let bc = sample_texture(m.base_texture, uv, true);
    let em = sample_texture(m.emissive_texture, uv, true);
    let mr = sample_texture(m.mr_texture, uv, false);
    return SurfacePoint(
        m.base_color * bc.xyz,
        m.alpha * bc.w,
        m.emission * em.xyz,
        clamp(m.metallic * mr.z, 0.0, 1.0),
        clamp(m.roughness * mr.y, 0.0, 1.0),
    );
}

fn emission_at(m: Material, prim: u32, b1: f32, b2: f32) -> vec3<f32> {
    if m.emissive_texture == NO_TEXTURE {
        return m.emission;
    }
    return m.emission * sample_texture(m.emissive_texture, tri_uv(prim, b1, b2), true).xyz;
}
