// A closure is outside the DSL.
use dem_codegen::dsl::Real;

#[dem_macros::kernel]
fn twice(a: Real) -> Real {
    let f = |x: Real| x * 2.0;
    f(a)
}

fn main() {}
