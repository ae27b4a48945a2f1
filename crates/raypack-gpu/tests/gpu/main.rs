//! GPU kernels against the CPU reference (`raypack_bvh::traverse`) on lavapipe or any adapter.
//!
//! For each kernel × reduction path × closest/any-hit × triangle test, on a random triangle
//! soup, a closed icosphere and the Stanford bunny, with camera and random rays: the GPU's
//! answers agree with the CPU reference per `raypack_bvh::compare` (same primitive or both
//! miss, t within 1e-5 relative; anything else must be a tie). The first differing rays are
//! printed with both hits.
//!
//! A missing adapter FAILS these tests unless `RAYPACK_GPU_TESTS=off`, which skips them with
//! a notice.

mod agreement;
mod compare;
mod layouts;
mod limits;
mod reduce;
mod scenes;
mod stats;
