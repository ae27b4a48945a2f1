// Pipeline-overridable constants of every kernel (set from Rust at pipeline creation).

// Invocations per workgroup; for trace_packet this is the packet size.
override WG_SIZE: u32 = 64u;
// Width of the pixel tile a workgroup covers for camera rays (its height is WG_SIZE / TILE_W).
override TILE_W: u32 = 8u;
// Camera rays generated per pixel tile instead of the caller's ray buffer.
override CAMERA_RAYS: bool = false;
// Any-hit (occlusion) query instead of closest hit.
override ANY_HIT: bool = false;
// Woop et al. 2013 watertight triangle test instead of Möller–Trumbore.
override WATERTIGHT: bool = false;
// Ize 2013 conservative slab test.
override CONSERVATIVE: bool = false;
