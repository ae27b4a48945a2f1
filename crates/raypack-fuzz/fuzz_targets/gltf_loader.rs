//! cargo-fuzz target `gltf_loader`: see [`raypack_fuzz::gltf_loader`] for what one input exercises.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    raypack_fuzz::gltf_loader(data);
});
