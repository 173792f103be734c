// Only the DSL's math methods exist on the device.
use dem_codegen::dsl::Real;

#[dem_macros::kernel]
fn gamma(a: Real) -> Real {
    a.gamma()
}

fn main() {}
