// Only the DSL's math methods exist on the device.
use dem::codegen::dsl::Real;

#[dem::kernel]
fn gamma(a: Real) -> Real {
    a.gamma()
}

fn main() {}
