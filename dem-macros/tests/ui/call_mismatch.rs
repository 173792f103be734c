// A call of another DSL function is checked against the callee's descriptor. The host accepts
// f64 for Real (Real is f64 there); the device does not (Real may be float).
use dem_dsl::Real;

#[dem_macros::kernel(crate = ::dem_dsl)]
fn half(v: Real) -> Real {
    v * 0.5
}

#[dem_macros::kernel(crate = ::dem_dsl)]
fn caller(x: f64) -> Real {
    let h: Real = half(x);
    h
}

fn main() {}
