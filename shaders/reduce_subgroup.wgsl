// Packet reductions with subgroup operations (Features::SUBGROUP): subgroupAny / subgroupAdd
// inside each subgroup, then one elected lane per subgroup folds its subgroup's result into
// workgroup atomics. Correct for any subgroup size and any number of subgroups per workgroup
// (8 on lavapipe, 32 on NVIDIA, 64 on AMD GCN; a partial last subgroup is fine). naga 30 has
// no subgroupElect(): the lane equal to subgroupBroadcastFirst(lane) is elected.

struct LaneIds {
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(subgroup_invocation_id) sg_lane: u32,
}

var<workgroup> sh_acc_a: atomic<u32>;
var<workgroup> sh_acc_b: atomic<u32>;
var<workgroup> sh_acc_vote: atomic<i32>;
var<workgroup> sh_red: vec4<i32>;

// Returns (OR of a, OR of b, sum of vote, 0) over the workgroup, as 0/1 for the ORs.
// Must be called by every invocation of the workgroup (uniform control flow).
fn packet_reduce(ids: LaneIds, a: bool, b: bool, vote: i32) -> vec4<i32> {
    let any_a = subgroupAny(a);
    let any_b = subgroupAny(b);
    let sum = subgroupAdd(vote);
    if ids.sg_lane == subgroupBroadcastFirst(ids.sg_lane) {
        if any_a {
            atomicOr(&sh_acc_a, 1u);
        }
        if any_b {
            atomicOr(&sh_acc_b, 1u);
        }
        if sum != 0 {
            atomicAdd(&sh_acc_vote, sum);
        }
    }
    workgroupBarrier();
    if ids.lid == 0u {
        sh_red = vec4<i32>(i32(atomicLoad(&sh_acc_a)), i32(atomicLoad(&sh_acc_b)), atomicLoad(&sh_acc_vote), 0);
        // Reset for the next call; its atomics come after this call's workgroupUniformLoad.
        atomicStore(&sh_acc_a, 0u);
        atomicStore(&sh_acc_b, 0u);
        atomicStore(&sh_acc_vote, 0);
    }
    return workgroupUniformLoad(&sh_red);
}
