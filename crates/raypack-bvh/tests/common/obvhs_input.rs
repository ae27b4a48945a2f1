//! The triangles as obvhs's type, for building its reference trees. Apart from `mod.rs`
//! because raypack-gpu's tests include that module and have no obvhs.

use glam::Vec3;

pub fn obvhs_triangles(tris: &[[Vec3; 3]]) -> Vec<obvhs::triangle::Triangle> {
    tris.iter()
        .map(|t| obvhs::triangle::Triangle {
            v0: t[0].into(),
            v1: t[1].into(),
            v2: t[2].into(),
        })
        .collect()
}
