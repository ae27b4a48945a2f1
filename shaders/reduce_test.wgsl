// A kernel that runs `packet_reduce` alone on crafted lane patterns: lane l of workgroup g
// reads lanes[g * WG_SIZE + l] = (a, b, vote, _) and lane 0 writes the reduction to out[g].
// Used by the tests to check both reduction paths on their own.

@group(0) @binding(0) var<storage, read> test_lanes: array<vec4<i32>>;
@group(0) @binding(1) var<storage, read_write> test_out: array<vec4<i32>>;

@compute @workgroup_size(WG_SIZE)
fn reduce_test(ids: LaneIds) {
    let group = ids.wg.y * ids.nwg.x + ids.wg.x;
    let l = test_lanes[group * WG_SIZE + ids.lid];
    let r = packet_reduce(ids, l.x != 0, l.y != 0, l.z);
    // A second call checks that the reduction state is reset between calls.
    let r2 = packet_reduce(ids, l.y != 0, l.x != 0, -l.z);
    if ids.lid == 0u {
        test_out[2u * group] = r;
        test_out[2u * group + 1u] = r2;
    }
}
