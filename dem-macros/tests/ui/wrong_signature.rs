// A wall motion takes (u32, Real): `time: f64` is refused even though Real is f64 on the host.
use dem_dsl::Real3;

#[dem_macros::wall_motion(crate = ::dem_dsl)]
fn lift(body: u32, time: f64) -> Real3 {
    Real3::new(0.0, 0.0, time as dem_dsl::Real)
}

fn main() {}
