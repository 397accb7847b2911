//! What a ray hit: the primitive identifier the scene's queries return and the lights' densities
//! take (a module of its own, below both).

/// What a ray hit.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Prim {
    Triangle { mesh: u32, tri: u32, b1: f32, b2: f32 },
    Sphere(u32),
    Ground,
}
