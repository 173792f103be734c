// Only the DSL's math methods exist on the device.
use dem_dsl::Real;

#[dem_macros::kernel(crate = ::dem_dsl)]
fn gamma(a: Real) -> Real {
    a.gamma()
}

fn main() {}
