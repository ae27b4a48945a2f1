// The viewer's present pass (`raypack view`): one full-screen triangle whose fragments read
// the per-pixel sums of the path tracer (or a whole shaded image), take the mean, tone-map it
// as `raypack render` writes a PNG (exposure, curve, then the sRGB transfer function), and
// write the target: the window's surface texture or an offscreen texture. `PathPixel`:
// path_pixel.wgsl, composed after this module.

struct Display {
    // Size of the traced image.
    width: u32,
    height: u32,
    // Size of the target (differs from the image while a resize is under way).
    target_width: u32,
    target_height: u32,
    // 1 / samples per pixel.
    scale: f32,
    // 2^exposure.
    gain: f32,
    // 0: ACES (Narkowicz), 1: Reinhard, 2: clamp.
    curve: u32,
    // 1: encode sRGB here (the target format is linear), 0: the target encodes it.
    encode_srgb: u32,
}

@group(0) @binding(0) var<uniform> display: Display;
@group(0) @binding(1) var<storage, read> pixels: array<PathPixel>;

@vertex
fn present_vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    // A triangle covering the clip square: (-1,-1), (3,-1), (-1,3).
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

// `ToneMap::map` of `raypack::path::tonemap`.
fn tone(v: f32) -> f32 {
    var x = v * display.gain;
    // Negatives and NaN to 0, as `if x > 0 { x } else { 0 }`.
    x = select(0.0, x, x > 0.0);
    var y = x;
    if display.curve == 0u {
        y = x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14);
    } else if display.curve == 1u {
        y = x / (1.0 + x);
    }
    return clamp(y, 0.0, 1.0);
}

// `linear_to_srgb8` of `raypack::output`, before the 8-bit rounding the target does.
fn srgb(x: f32) -> f32 {
    if x <= 0.0031308 {
        return 12.92 * x;
    }
    return 1.055 * pow(x, 1.0 / 2.4) - 0.055;
}

@fragment
fn present_fs(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let p = vec2<u32>(pos.xy);
    let x = min(p.x * display.width / max(display.target_width, 1u), display.width - 1u);
    let y = min(p.y * display.height / max(display.target_height, 1u), display.height - 1u);
    let c = pixels[y * display.width + x].color * display.scale;
    var rgb = vec3<f32>(tone(c.x), tone(c.y), tone(c.z));
    if display.encode_srgb == 1u {
        rgb = vec3<f32>(srgb(rgb.x), srgb(rgb.y), srgb(rgb.z));
    }
    return vec4<f32>(rgb, 1.0);
}
