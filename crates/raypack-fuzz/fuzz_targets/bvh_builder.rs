//! cargo-fuzz target `bvh_builder`: see [`raypack_fuzz::bvh_builder`] for what one input exercises.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    raypack_fuzz::bvh_builder(data);
});
