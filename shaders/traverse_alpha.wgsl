// traverse_alpha: the masked variant's any-hit filter, run on every triangle hit of the leaf
// test (traverse.wgsl's, trace_packet.wgsl's and trace_cwbvh.wgsl's; closest and any hit
// alike) so that rays pass through the holes of alpha-masked surfaces. Composed only for
// scenes with masked materials (`GpuScene::set_alpha_mask`).
// Twin: `raypack::path::alpha::AlphaMask::passes`.
//
// Group 2: per triangle (original index) two vec4 records: (uv0, uv1), (uv2, threshold,
// texture slot bits). The hit passes when the slot's alpha at the hit's UV reaches the
// threshold (<= 0: always, no slot: alpha 1): `tex_data`'s bilinear alpha
// (texture_bilinear.wgsl, composed after this module; `raypack_scene::Texture::sample`'s .w).

@group(2) @binding(0) var<storage, read> alpha_tris: array<vec4<f32>>;
@group(2) @binding(1) var<storage, read> tex_data: array<u32>;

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
        a = texture_bilinear(slot, uv, false).w;
    }
    return a >= r1.z;
}
