// DSL functions for the unit tests of this crate, in the kernel DSL. Not a module: the build
// script translates this file like `builtin_hashes.dsl.rs`, and `lib.rs` includes the result in
// its `#[cfg(test)] mod test_functions` (which imports `Real` and `Real3`).

// hash.rs: a custom hash.
#[hash]
pub fn plain(x: i64, y: i64, z: i64) -> u64 {
    (x as u64) ^ ((y as u64) << 1) ^ ((z as u64) << 2)
}

// render.rs: a body force and a wall motion that share a helper.
#[kernel]
pub fn ramp(time: Real) -> Real {
    time.min(1.0)
}

#[body_force]
pub fn ramped_lift(_x: Real3, _v: Real3, m: Real, _r: Real, t: Real) -> Real3 {
    let k: Real = ramp(t);
    Real3::new(0.0, 0.0, m * k)
}

#[wall_motion]
pub fn ramped_wall(_body: u32, t: Real) -> Real3 {
    let k: Real = ramp(t);
    Real3::new(k, 0.0, 0.0)
}

// spec.rs: body forces in the precision's `real` and in `double`.
#[body_force]
pub fn still(
    _x: crate::dsl::Real3,
    _v: crate::dsl::Real3,
    _m: crate::dsl::Real,
    _r: crate::dsl::Real,
    _t: crate::dsl::Real,
) -> crate::dsl::Real3 {
    crate::dsl::Real3::ZERO
}

#[body_force]
#[allow(clippy::unnecessary_cast)] // Real is f64 on the host; the DSL converts only with `as`
pub fn in_double(
    x: crate::dsl::Real3,
    _v: crate::dsl::Real3,
    m: crate::dsl::Real,
    _r: crate::dsl::Real,
    _t: crate::dsl::Real,
) -> crate::dsl::Real3 {
    let k: f64 = 2.0;
    x * ((m as f64 * k) as crate::dsl::Real)
}
