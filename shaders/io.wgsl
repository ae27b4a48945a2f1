// Bindings of group 0 (per dispatch) shared by trace_single and trace_packet. Group 1 (the
// scene: node and triangle chunks, `load_node` / `load_tri`) is generated in Rust by
// `raypack_gpu::compose` because the number of chunks is a variant.

@group(0) @binding(0) var<uniform> params: TraceParams;
@group(0) @binding(1) var<uniform> camera: CameraParams;
@group(0) @binding(2) var<storage, read> rays: array<Ray>;
@group(0) @binding(3) var<storage, read_write> out_hits: array<Hit>;
@group(0) @binding(4) var<storage, read_write> out_bits: array<atomic<u32>>;
// [STATUS_ERRORS]: STATUS_* bits; [STATUS_MAX_ITERATIONS]: the most loop iterations any
// ray or packet took.
@group(0) @binding(5) var<storage, read_write> status: array<atomic<u32>, 4>;

fn report_error(bits: u32) {
    atomicOr(&status[STATUS_ERRORS], bits);
}

fn report_iterations(n: u32) {
    atomicMax(&status[STATUS_MAX_ITERATIONS], n);
}

// Counts one more step of a traversal loop; true, with the error reported, past the cap: a
// corrupt BVH (a cycle) ends in an error flag, not a hang.
fn iteration_capped(iterations: ptr<function, u32>) -> bool {
    *iterations += 1u;
    if *iterations > params.iteration_cap {
        report_error(STATUS_ITERATION_CAP);
        return true;
    }
    return false;
}

// Closest-hit kernels write the hit; any-hit kernels set the ray's bit in the occlusion bitset.
fn store_result(index: u32, hit: Hit) {
    /*stat store(index)*/
    if ANY_HIT {
        if hit.prim != INVALID_PRIM {
            atomicOr(&out_bits[index >> 5u], 1u << (index & 31u));
        }
    } else {
        var h = hit;
        if h.prim == INVALID_PRIM {
            h = miss_hit();
        }
        out_hits[index] = h;
    }
}
