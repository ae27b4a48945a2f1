//! cargo-fuzz target `obj_loader`: see [`raypack_fuzz::obj_loader`] for what one input exercises.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    raypack_fuzz::obj_loader(data);
});
