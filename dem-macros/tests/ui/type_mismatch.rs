// Real and f32 differ on the device (Real may be double): no implicit conversion.
use dem_dsl::Real;

#[dem_macros::kernel(crate = ::dem_dsl)]
fn mixed(a: Real, b: f32) -> Real {
    a + b
}

fn main() {}
