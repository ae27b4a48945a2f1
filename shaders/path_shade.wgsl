// Stage 2 of the path tracer, once per bounce: applies the previous shadow ray's verdict,
// then shades each lane's hit — emission (MIS-weighted against light sampling unless the ray
// came from the camera), one light sample (next-event estimation), one sample of the glTF
// BSDF (path_bsdf.wgsl), Russian roulette — and writes the next path ray and the shadow ray. Twin:
// `raypack::path::cpu::path_shade`.

@group(0) @binding(5) var<storage, read> hits: array<Hit>;
@group(0) @binding(6) var<storage, read> shade_tris: array<ShadeTri>;
@group(0) @binding(8) var<storage, read_write> shadows: array<Ray>;
@group(0) @binding(11) var<storage, read> occluded_bits: array<u32>;

struct Surface {
    position: vec3<f32>,
    // Geometric and shading normals, facing the ray.
    ng: vec3<f32>,
    ns: vec3<f32>,
}

// Mirrors `raypack::render::surface` (position pushed off along the ray-facing normal).
fn surface(ray: Ray, hit: Hit, ng_raw: vec3<f32>) -> Surface {
    let ng = select(ng_raw, -ng_raw, dot(ng_raw, ray.dir) > 0.0);
    let ns = shading_normal(hit, ng, ray.dir);
    let position = offset_ray_origin(ray.origin + ray.dir * hit.t, ng);
    return Surface(position, ng, ns);
}

fn shade_lane(lane: u32) {
    var st = paths[lane];
    let blocked = (occluded_bits[lane >> 5u] >> (lane & 31u)) & 1u;
    if blocked == 0u {
        st.radiance += st.nee;
    }
    st.nee = vec3<f32>(0.0);
    var next = empty_ray();
    var shadow = empty_ray();
    let hit = hits[lane];
    if st.alive == 0u {
        // Finished: nothing to do.
    } else if hit.prim == INVALID_PRIM {
        st.radiance += st.throughput * env_miss(rays[lane].dir, st.pdf);
        st.alive = 0u;
    } else {
        let ray = rays[lane];
        let ps = lane_pixel_sample(lane);
        let pixel = sampler_pixel(ps.x);
        let tri = shade_tris[hit.prim];
        let s = surface(ray, hit, tri.ng);
        let m = load_material(tri.material);
        let sp = surface_point(m, hit.prim, hit.u, hit.v);
        if st.depth == 0u {
            st.albedo = sp.base_color;
            st.normal = s.ns;
            st.hit_t = hit.t * length(ray.dir);
        }

        // Emission, on the side the normal points to unless double-sided.
        let cos_e = dot(tri.ng, ray.dir);
        if max3(sp.emission) > 0.0 && (cos_e < 0.0 || m.double_sided != 0u) {
            var w = 1.0;
            if st.pdf > 0.0 {
                w = power_heuristic(st.pdf, light_pdf(m.light_density, hit.t, abs(cos_e)));
            }
            st.radiance += st.throughput * sp.emission * w;
        }
        st.depth += 1u;
        if st.depth > params.max_bounces {
            st.alive = 0u;
        } else {
            let bsdf = Bsdf(sp.base_color, sp.metallic, sp.roughness, m.specular);
            let wo = -normalize(ray.dir);
            // Next-event estimation: one light sample, MIS-weighted against the BSDF.
            let ul = sample4(pixel, ps.y, dim_light(st.depth));
            let ls = sample_light(s.position, ul.xyz);
            if ls.valid {
                let cos = dot(s.ns, ls.wi);
                if cos > 0.0 && dot(s.ng, ls.wi) > 0.0 && ls.pdf > 0.0 {
                    let l = lights[ls.light];
                    var li = ls.li;
                    if l.kind == LIGHT_TRIANGLE {
                        li = emission_at(load_material(l.material), l.prim, ls.bary.x, ls.bary.y);
                    }
                    if max3(li) > 0.0 {
                        var w = 1.0;
                        if !ls.delta {
                            w = power_heuristic(ls.pdf, bsdf_pdf(bsdf, s.ns, wo, ls.wi));
                        }
                        let f = bsdf_eval(bsdf, s.ns, wo, ls.wi);
                        st.nee = st.throughput * f * li * (cos * w / ls.pdf);
                        shadow = ls.shadow;
                        st.rays += 1u;
                    }
                }
            }

            // BSDF sample about the shading normal, kept above the surface.
            let ub = sample4(pixel, ps.y, dim_bsdf(st.depth));
            let wi = bsdf_sample(bsdf, s.ns, wo, ub.xyz);
            let cos = dot(s.ns, wi);
            let pdf = bsdf_pdf(bsdf, s.ns, wo, wi);
            var alive = cos > 0.0 && dot(s.ng, wi) > 0.0 && pdf > 0.0;
            var beta = vec3<f32>(0.0);
            if alive {
                beta = st.throughput * bsdf_eval(bsdf, s.ns, wo, wi) * (cos / pdf);
            }
            st.pdf = pdf;
            if st.depth >= RR_START {
                let survive = min(max3(beta), 1.0);
                alive = alive && ul.w < survive;
                if alive {
                    beta = beta / survive;
                }
            }
            st.throughput = beta;
            st.alive = select(0u, 1u, alive);
            if alive {
                next = Ray(s.position, 0.0, wi, f32_inf());
                st.rays += 1u;
            }
        }
    }
    paths[lane] = st;
    rays[lane] = next;
    shadows[lane] = shadow;
}

@compute @workgroup_size(PATH_WG_SIZE)
fn path_shade(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    for (var lane = gid.x; lane < params.lanes; lane += grid_size(groups)) {
        shade_lane(lane);
    }
}
