// Rays from the caller's buffer: workgroup `group` takes rays group * WG_SIZE .. + WG_SIZE
// (consecutive rays form a packet, so a caller who sorts rays coherently gets coherent packets).
fn fetch_ray(group: u32, lid: u32) -> RaySlot {
    let index = group * WG_SIZE + lid;
    if index >= params.ray_count {
        return RaySlot(Ray(vec3<f32>(0.0), 0.0, vec3<f32>(0.0, 0.0, 1.0), 0.0), index, false);
    }
    return RaySlot(rays[index], index, true);
}
