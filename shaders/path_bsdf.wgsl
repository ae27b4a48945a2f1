// The glTF metallic-roughness BSDF: Lambert under a Fresnel-weighted GGX layer for
// dielectrics, tinted GGX for metals, mixed by metallic; one-sample MIS over the two lobes.
// Twin of `raypack::path::bsdf`, operation for operation (see there for the references).

struct Bsdf {
    base_color: vec3<f32>,
    metallic: f32,
    roughness: f32,
    specular: f32,
}

const MIN_ALPHA: f32 = 1e-3;
const PI: f32 = 3.1415927;

fn luminance(c: vec3<f32>) -> f32 {
    return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
}

fn schlick_weight(c: f32) -> f32 {
    let m = clamp(1.0 - c, 0.0, 1.0);
    let m2 = m * m;
    return m2 * m2 * m;
}

fn alpha_of(roughness: f32) -> f32 {
    return max(roughness * roughness, MIN_ALPHA);
}

fn ggx_d(n_h: f32, a2: f32) -> f32 {
    let t = n_h * n_h * (a2 - 1.0) + 1.0;
    return a2 / (PI * t * t);
}

fn ggx_v(n_l: f32, n_v: f32, a2: f32) -> f32 {
    let gl = n_v * sqrt(n_l * n_l * (1.0 - a2) + a2);
    let gv = n_l * sqrt(n_v * n_v * (1.0 - a2) + a2);
    let s = gl + gv;
    return select(0.0, 0.5 / s, s > 0.0);
}

fn specular_probability(b: Bsdf, n_v: f32) -> f32 {
    let fw = schlick_weight(n_v);
    let dielectric_f = b.specular * (0.04 + 0.96 * fw);
    let metal_f = luminance(b.base_color) * (1.0 - fw) + fw;
    let w_spec = (1.0 - b.metallic) * dielectric_f + b.metallic * metal_f;
    let w_diff = (1.0 - b.metallic) * luminance(b.base_color) * (1.0 - dielectric_f);
    return select(0.0, w_spec / (w_spec + w_diff), w_spec > 0.0);
}

fn safe_normalize(v: vec3<f32>) -> vec3<f32> {
    let len = length(v);
    return select(vec3<f32>(0.0), v / len, len > 0.0);
}

fn bsdf_eval(b: Bsdf, n: vec3<f32>, wo: vec3<f32>, wi: vec3<f32>) -> vec3<f32> {
    let n_l = dot(n, wi);
    let n_v = max(dot(n, wo), 1e-4);
    if n_l <= 0.0 {
        return vec3<f32>(0.0);
    }
    let diffuse = b.base_color * INV_PI;
    let h = safe_normalize(wo + wi);
    let v_h = max(dot(wo, h), 0.0);
    let fw = schlick_weight(v_h);
    let dielectric_f = b.specular * (0.04 + 0.96 * fw);
    var spec = 0.0;
    if b.specular > 0.0 || b.metallic > 0.0 {
        let a = alpha_of(b.roughness);
        let a2 = a * a;
        spec = ggx_v(n_l, n_v, a2) * ggx_d(max(dot(n, h), 0.0), a2);
    }
    let dielectric = diffuse * (1.0 - dielectric_f) + vec3<f32>(spec * dielectric_f);
    let metal = (b.base_color + (vec3<f32>(1.0) - b.base_color) * fw) * spec;
    return dielectric * (1.0 - b.metallic) + metal * b.metallic;
}

fn bsdf_pdf(b: Bsdf, n: vec3<f32>, wo: vec3<f32>, wi: vec3<f32>) -> f32 {
    let n_l = dot(n, wi);
    if n_l <= 0.0 {
        return 0.0;
    }
    let n_v = max(dot(n, wo), 1e-4);
    let ps = specular_probability(b, n_v);
    var pdf = (1.0 - ps) * n_l * INV_PI;
    if ps > 0.0 {
        let h = safe_normalize(wo + wi);
        let v_h = dot(wo, h);
        if v_h > 0.0 {
            let a = alpha_of(b.roughness);
            let n_h = max(dot(n, h), 0.0);
            pdf += ps * ggx_d(n_h, a * a) * n_h / (4.0 * v_h);
        }
    }
    return pdf;
}

fn lobe_direction(n: vec3<f32>, cos_t: f32, phi: f32) -> vec3<f32> {
    let tb = orthonormal_pair(n);
    let sin_t = sqrt(max(1.0 - cos_t * cos_t, 0.0));
    return normalize(tb[0] * (sin_t * cos(phi)) + tb[1] * (sin_t * sin(phi)) + n * cos_t);
}

fn bsdf_sample(b: Bsdf, n: vec3<f32>, wo: vec3<f32>, u: vec3<f32>) -> vec3<f32> {
    let ps = specular_probability(b, max(dot(n, wo), 1e-4));
    if u.z >= ps {
        return cosine_direction(n, u.x, u.y);
    }
    let a = alpha_of(b.roughness);
    let cos_h = sqrt(max((1.0 - u.x) / (1.0 + (a * a - 1.0) * u.x), 0.0));
    let h = lobe_direction(n, cos_h, 2.0 * PI * u.y);
    return 2.0 * dot(wo, h) * h - wo;
}
