// The image environment: radiance per texel of an equirectangular map, sampled by next-event
// estimation in proportion to luminance x sin(theta). Twin of `raypack::path::env` (see
// there for the layout of `env_data`) and `raypack_scene::Environment` (the mapping).

@group(0) @binding(15) var<storage, read> env_data: array<f32>;

fn env_uv(d: vec3<f32>) -> vec2<f32> {
    let u = 0.5 + atan2(d.x, -d.z) * (0.5 / PI);
    let v = acos(clamp(d.y, -1.0, 1.0)) * (1.0 / PI);
    return vec2<f32>(u, v);
}

fn env_direction(uv: vec2<f32>) -> vec3<f32> {
    let theta = PI * uv.y;
    let phi = 2.0 * PI * (uv.x - 0.5);
    let s = sin(theta);
    return vec3<f32>(s * sin(phi), cos(theta), -s * cos(phi));
}

// Radiance (xyz) and density over (u, v) (w) of the texel holding `uv`.
fn env_texel(uv: vec2<f32>) -> vec4<f32> {
    let i = min(u32(max(uv.x * f32(params.env_width), 0.0)), params.env_width - 1u);
    let j = min(u32(max(uv.y * f32(params.env_height), 0.0)), params.env_height - 1u);
    let k = 4u * (j * params.env_width + i);
    return vec4<f32>(env_data[k], env_data[k + 1u], env_data[k + 2u], env_data[k + 3u]);
}

fn env_pdf(d: vec3<f32>) -> f32 {
    let uv = env_uv(d);
    let sin_t = sin(PI * uv.y);
    if sin_t <= 0.0 {
        return 0.0;
    }
    return env_texel(uv).w / (2.0 * PI * PI * sin_t);
}

fn env_miss(dir: vec3<f32>, bsdf_pdf: f32) -> vec3<f32> {
    let d = normalize(dir);
    var w = 1.0;
    if bsdf_pdf > 0.0 {
        w = power_heuristic(bsdf_pdf, params.env_select * env_pdf(d));
    }
    return env_texel(env_uv(d)).xyz * w;
}

// The CDF interval (of `n` entries from `base`) holding `u`, and u's position in it.
fn env_pick(base: u32, n: u32, u: f32) -> vec2<f32> {
    var lo = 0u;
    var hi = n - 1u;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        if u < env_data[base + mid] {
            hi = mid;
        } else {
            lo = mid + 1u;
        }
    }
    let below = select(env_data[base + lo - 1u], 0.0, lo == 0u);
    let width = env_data[base + lo] - below;
    let f = select(0.5, clamp((u - below) / width, 0.0, 0.99999994), width > 0.0);
    return vec2<f32>(f32(lo), f);
}

fn sample_env_light(x: vec3<f32>, u: vec2<f32>, select_pdf: f32, light: u32) -> LightSample {
    let w = params.env_width;
    let h = params.env_height;
    let marginal = 4u * w * h;
    let row = env_pick(marginal, h, u.x);
    let col = env_pick(marginal + h + u32(row.x) * w, w, u.y);
    let uv = vec2<f32>((col.x + col.y) / f32(w), (row.x + row.y) / f32(h));
    let d = env_direction(uv);
    let t = env_texel(env_uv(d));
    let pdf = env_pdf(d);
    return LightSample(d, select_pdf * pdf, t.xyz, false, Ray(x, 0.0, d, f32_inf()), true, light, vec2<f32>(0.0));
}
