// Real and f32 differ on the device (Real may be double): no implicit conversion.
use dem_codegen::dsl::Real;

#[dem_macros::kernel]
fn mixed(a: Real, b: f32) -> Real {
    a + b
}

fn main() {}
