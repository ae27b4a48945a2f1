// Bilinear fetch from packed texture slots at full resolution with the sampler's wrap modes,
// sRGB decoded per texel before filtering (twin: `raypack_scene::Texture::sample`). Composed
// after path_texture.wgsl (materials) and after traverse_alpha.wgsl (the alpha test); each of
// those declares `tex_data` in its own group and binding, packed as
// `raypack::path::material::pack_textures` packs: per slot a header of 4 words (texel offset,
// width, height, wrap u | wrap v << 2), then RGBA8 texels, one word each.

fn srgb_to_linear(c: f32) -> f32 {
    return select(pow((c + 0.055) / 1.055, 2.4), c / 12.92, c <= 0.04045);
}

fn wrap_index(mode: u32, i: i32, n: u32) -> u32 {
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

fn texel(offset: u32, width: u32, x: u32, y: u32, srgb: bool) -> vec4<f32> {
    let t = unpack4x8unorm(tex_data[offset + y * width + x]);
    if srgb {
        return vec4<f32>(srgb_to_linear(t.x), srgb_to_linear(t.y), srgb_to_linear(t.z), t.w);
    }
    return t;
}

// Saturating f32 -> i32 (what Rust's `as` does; WGSL's conversion of an out-of-range value is
// implementation-defined).
fn to_i32(x: f32) -> i32 {
    return i32(clamp(x, -2147483520.0, 2147483520.0));
}

// The bilinear RGBA of texture slot `slot` at `uv_in`.
fn texture_bilinear(slot: u32, uv_in: vec2<f32>, srgb: bool) -> vec4<f32> {
    let h = 4u * slot;
    let offset = tex_data[h];
    let width = tex_data[h + 1u];
    let height = tex_data[h + 2u];
    let wrap = tex_data[h + 3u];
    // Non-finite coordinates (all exponent bits set) sample at 0.
    let finite = (bitcast<vec2<u32>>(uv_in) & vec2<u32>(0x7f800000u)) != vec2<u32>(0x7f800000u);
    let uv = select(vec2<f32>(0.0), uv_in, finite);
    let x = uv.x * f32(width) - 0.5;
    let y = uv.y * f32(height) - 0.5;
    let x0 = floor(x);
    let y0 = floor(y);
    let fx = x - x0;
    let fy = y - y0;
    let ix = to_i32(x0);
    let iy = to_i32(y0);
    // `saturating_add(1)`, as the twin.
    let xa = wrap_index(wrap & 3u, ix, width);
    let xb = wrap_index(wrap & 3u, select(ix + 1, ix, ix == 2147483647), width);
    let ya = wrap_index(wrap >> 2u, iy, height);
    let yb = wrap_index(wrap >> 2u, select(iy + 1, iy, iy == 2147483647), height);
    let top = texel(offset, width, xa, ya, srgb) * (1.0 - fx) + texel(offset, width, xb, ya, srgb) * fx;
    let bottom = texel(offset, width, xa, yb, srgb) * (1.0 - fx) + texel(offset, width, xb, yb, srgb) * fx;
    return top * (1.0 - fy) + bottom * fy;
}
