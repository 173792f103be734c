// Real and f32 differ on the device (Real may be double): no implicit conversion.
use dem::codegen::dsl::Real;

#[dem::kernel]
fn mixed(a: Real, b: f32) -> Real {
    a + b
}

fn main() {}
