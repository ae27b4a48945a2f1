// Light sampling for next-event estimation; twin of `raypack::path::lights`, operation for
// operation. One table of every light, sampled by power through its CDF.

@group(0) @binding(7) var<storage, read> lights: array<PathLight>;

struct LightSample {
    // Unit direction to the light.
    wi: vec3<f32>,
    // Solid-angle density (area lights) or selection probability (punctual lights).
    pdf: f32,
    // Radiance (area lights) or irradiance at normal incidence (punctual lights).
    li: vec3<f32>,
    // A punctual light: no MIS weight.
    delta: bool,
    shadow: Ray,
    // False when the chosen light sends nothing towards the shading point.
    valid: bool,
    // The light's index; for triangles, the barycentrics of the point sampled.
    light: u32,
    bary: vec2<f32>,
}

fn no_light() -> LightSample {
    return LightSample(vec3<f32>(0.0), 0.0, vec3<f32>(0.0), false, empty_ray(), false, 0u, vec2<f32>(0.0));
}

// The light whose CDF interval holds `u` (binary search; the table is not empty).
fn pick_light(u: f32) -> u32 {
    var lo = 0u;
    var hi = params.light_count - 1u;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        if u < lights[mid].cdf {
            hi = mid;
        } else {
            lo = mid + 1u;
        }
    }
    return lo;
}

fn spot_falloff(cos_theta: f32, cos_inner: f32, cos_outer: f32) -> f32 {
    let scale = 1.0 / max(cos_inner - cos_outer, 1e-4);
    let t = clamp((cos_theta - cos_outer) * scale, 0.0, 1.0);
    return t * t;
}

fn light_pdf(light_density: f32, dist: f32, cos_l: f32) -> f32 {
    return select(0.0, light_density * dist * dist / cos_l, cos_l > 0.0);
}

fn sample_light(x: vec3<f32>, u: vec3<f32>) -> LightSample {
    if params.light_count == 0u {
        return no_light();
    }
    let index = pick_light(u.x);
    let l = lights[index];
    if l.kind == LIGHT_TRIANGLE {
        let y = sample_triangle(l.p0, l.e1, l.e2, u.y, u.z);
        let su = sqrt(u.y);
        let bary = vec2<f32>(su * (1.0 - u.z), su * u.z);
        let c = cross(l.e1, l.e2);
        let clen = length(c);
        let n = select(vec3<f32>(0.0), c / clen, clen > 0.0);
        let to = y - x;
        let d2 = dot(to, to);
        if d2 <= 0.0 {
            return no_light();
        }
        let wi = to / sqrt(d2);
        var cos_l = -dot(n, wi);
        if l.double_sided != 0u {
            cos_l = abs(cos_l);
        }
        if cos_l <= 0.0 {
            return no_light();
        }
        // Both ends pushed off their surfaces: the ray stops short of the light.
        let facing = select(n, -n, dot(n, to) > 0.0);
        let target_point = offset_ray_origin(y, facing);
        return LightSample(wi, l.pdf * d2 / cos_l, l.emission, false, Ray(x, 0.0, target_point - x, 1.0), true, index, bary);
    }
    if l.kind == LIGHT_ENV {
        return sample_env_light(x, u.yz, l.pdf, index);
    }
    if l.kind == LIGHT_DIRECTIONAL {
        let wi = -l.e1;
        return LightSample(wi, l.pdf, l.emission, true, Ray(x, 0.0, wi, f32_inf()), true, index, vec2<f32>(0.0));
    }
    let to = l.p0 - x;
    let d2 = dot(to, to);
    if d2 <= 0.0 {
        return no_light();
    }
    let wi = to / sqrt(d2);
    var falloff = 1.0;
    if l.kind == LIGHT_SPOT {
        falloff = spot_falloff(-dot(wi, l.e1), l.cos_inner, l.cos_outer);
    }
    return LightSample(wi, l.pdf, l.emission * (falloff / d2), true, Ray(x, 0.0, to, 1.0), true, index, vec2<f32>(0.0));
}
