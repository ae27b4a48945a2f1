// traverse_alpha: the masked variant's any-hit filter, run on every triangle hit of the leaf
// test (closest and any hit alike) so that rays pass through the holes of alpha-masked
// surfaces. Composed only for scenes with masked materials (`GpuScene::set_alpha_mask`).
// Twin: `raypack::path::alpha::AlphaMask::passes`.
//
// Group 2: per triangle (original index) two vec4 records: (uv0, uv1), (uv2, threshold,
// texture slot bits). The hit passes when the slot's alpha at the hit's UV reaches the
// threshold (<= 0: always, no slot: alpha 1). `alpha_texels` is packed as
// `raypack::path::material::pack_textures` packs: per slot a 4-word header (texel offset,
// width, height, wrap u | wrap v << 2), then RGBA8 texels, one word each.

@group(2) @binding(0) var<storage, read> alpha_tris: array<vec4<f32>>;
@group(2) @binding(1) var<storage, read> alpha_texels: array<u32>;

fn alpha_wrap(mode: u32, i: i32, n: u32) -> u32 {
    let m = i32(n);
    if mode == 1u {
        return u32(clamp(i, 0, m - 1));
    }
    if mode == 2u {
        let p = ((i % (2 * m)) + 2 * m) % (2 * m);
        return u32(select(2 * m - 1 - p, p, p < m));
    }
    return u32(((i % m) + m) % m);
}

fn alpha_texel(offset: u32, width: u32, x: u32, y: u32) -> f32 {
    return unpack4x8unorm(alpha_texels[offset + y * width + x]).w;
}

// Bilinear alpha of texture slot `slot` at `uv_in` (raypack_scene::Texture::sample's .w).
fn alpha_sample(slot: u32, uv_in: vec2<f32>) -> f32 {
    let h = 4u * slot;
    let offset = alpha_texels[h];
    let width = alpha_texels[h + 1u];
    let height = alpha_texels[h + 2u];
    let wrap = alpha_texels[h + 3u];
    let finite = (bitcast<vec2<u32>>(uv_in) & vec2<u32>(0x7f800000u)) != vec2<u32>(0x7f800000u);
    let uv = select(vec2<f32>(0.0), uv_in, finite);
    let x = uv.x * f32(width) - 0.5;
    let y = uv.y * f32(height) - 0.5;
    let x0 = floor(x);
    let y0 = floor(y);
    let fx = x - x0;
    let fy = y - y0;
    let ix = i32(clamp(x0, -2147483520.0, 2147483520.0));
    let iy = i32(clamp(y0, -2147483520.0, 2147483520.0));
    let xa = alpha_wrap(wrap & 3u, ix, width);
    let xb = alpha_wrap(wrap & 3u, ix + 1, width);
    let ya = alpha_wrap(wrap >> 2u, iy, height);
    let yb = alpha_wrap(wrap >> 2u, iy + 1, height);
    let top = alpha_texel(offset, width, xa, ya) * (1.0 - fx) + alpha_texel(offset, width, xb, ya) * fx;
    let bottom = alpha_texel(offset, width, xa, yb) * (1.0 - fx) + alpha_texel(offset, width, xb, yb) * fx;
    return top * (1.0 - fy) + bottom * fy;
}

fn alpha_pass(prim: u32, u: f32, v: f32) -> bool {
    let r1 = alpha_tris[2u * prim + 1u];
    if r1.z <= 0.0 {
        return true;
    }
    let slot = bitcast<u32>(r1.w);
    var a = 1.0;
    if slot != 0xffffffffu {
        let r0 = alpha_tris[2u * prim];
        let uv = r0.xy * (1.0 - u - v) + r0.zw * u + r1.xy * v;
        a = alpha_sample(slot, uv);
    }
    return a >= r1.z;
}
