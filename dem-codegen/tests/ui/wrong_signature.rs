// A wall motion takes (u32, Real): `time: f64` is refused even though Real is f64 on the host.
use dem_codegen::dsl::Real3;

#[dem_macros::wall_motion]
fn lift(body: u32, time: f64) -> Real3 {
    Real3::new(0.0, 0.0, time as dem_codegen::dsl::Real)
}

fn main() {}
