// `helper` is an ordinary Rust function, not a DSL one: there is no device code to call.
use dem_dsl::Real;

fn helper(x: Real) -> Real {
    x + 1.0
}

#[dem_macros::kernel(crate = ::dem_dsl)]
fn uses_helper(a: Real) -> Real {
    let b: Real = helper(a);
    b
}

fn main() {}
