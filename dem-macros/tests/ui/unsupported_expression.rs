// A closure is outside the DSL.
use dem_dsl::Real;

#[dem_macros::kernel(crate = ::dem_dsl)]
fn twice(a: Real) -> Real {
    let f = |x: Real| x * 2.0;
    f(a)
}

fn main() {}
