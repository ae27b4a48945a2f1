// Where a kernel's rays come from (override CAMERA_RAYS): the caller's buffer, or camera rays
// generated per pixel tile. Either way `fetch_ray(group, lid)` gives lane `lid` of workgroup
// `group` its ray, the index its result goes to, and whether the lane has a ray at all.

// Rays from the caller's buffer: workgroup `group` takes rays group * WG_SIZE .. + WG_SIZE
// (consecutive rays form a packet, so a caller who sorts rays coherently gets coherent packets).
fn fetch_buffer_ray(group: u32, lid: u32) -> RaySlot {
    let index = group * WG_SIZE + lid;
    if index >= params.ray_count {
        return RaySlot(Ray(vec3<f32>(0.0), 0.0, vec3<f32>(0.0, 0.0, 1.0), 0.0), index, false);
    }
    return RaySlot(rays[index], index, true);
}

// Camera rays: workgroup `group` is a TILE_W x (WG_SIZE / TILE_W) pixel tile (tiles row-major
// over the image), lane `lid` its pixel (row-major in the tile). Pixel (i, j) gets the
// pixel-centre ray of shared/peers/scene.py's `camera_rays`:
//   sx = (2 (i + 0.5) / width - 1) * tan(fov/2) * aspect   (folded into camera.right)
//   sy = (1 - 2 (j + 0.5) / height) * tan(fov/2)           (folded into camera.up)
//   d  = normalize(forward + sx * right + sy * up), ray index j * width + i.
// In a band, local row j is image row first_row + j of full_height rows.
fn camera_ray(i: u32, j: u32) -> Ray {
    let sx = 2.0 * (f32(i) + 0.5) / f32(camera.width) - 1.0;
    let sy = 1.0 - 2.0 * (f32(camera.first_row + j) + 0.5) / f32(camera.full_height);
    let d = normalize(camera.forward + sx * camera.right + sy * camera.up);
    return Ray(camera.eye, 0.0, d, f32_inf());
}

fn fetch_camera_ray(group: u32, lid: u32) -> RaySlot {
    let tile_h = WG_SIZE / TILE_W;
    let tiles_x = (camera.width + TILE_W - 1u) / TILE_W;
    let tx = group % tiles_x;
    let ty = group / tiles_x;
    let i = tx * TILE_W + lid % TILE_W;
    let j = ty * tile_h + lid / TILE_W;
    let index = j * camera.width + i;
    let valid = i < camera.width && j < camera.height;
    return RaySlot(camera_ray(i, j), index, valid);
}

fn fetch_ray(group: u32, lid: u32) -> RaySlot {
    /*stat reset*/
    if CAMERA_RAYS {
        return fetch_camera_ray(group, lid);
    }
    return fetch_buffer_ray(group, lid);
}
