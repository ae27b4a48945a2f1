// Packet reductions through workgroup memory only (always available): every lane writes its
// (a, b, vote) triple, a tree of pairwise sums folds them into lane 0, and the result is read
// back with workgroupUniformLoad so callers may branch on it around barriers. Works for any
// WG_SIZE up to 1024 (strides run over the powers of two below WG_SIZE).

struct LaneIds {
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
}

var<workgroup> sh_lanes: array<vec4<i32>, WG_SIZE>;
var<workgroup> sh_red: vec4<i32>;

// Returns (OR of a, OR of b, sum of vote, 0) over the workgroup, as 0/1 for the ORs.
// Must be called by every invocation of the workgroup (uniform control flow).
fn packet_reduce(ids: LaneIds, a: bool, b: bool, vote: i32) -> vec4<i32> {
    let lid = ids.lid;
    sh_lanes[lid] = vec4<i32>(select(0, 1, a), select(0, 1, b), vote, 0);
    workgroupBarrier();
    // The strides are literals so that each barrier sits in uniform control flow (naga treats
    // a function-local loop counter as non-uniform).
    REDUCE_STEPS
    if lid == 0u {
        let r = sh_lanes[0];
        sh_red = vec4<i32>(select(0, 1, r.x > 0), select(0, 1, r.y > 0), r.z, 0);
    }
    return workgroupUniformLoad(&sh_red);
}
