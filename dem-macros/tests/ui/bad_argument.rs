// The one argument of a DSL attribute is `crate = path`; the refused function's callers still
// compile (it is replaced by a stub).
#[dem_macros::hash(krate = ::dem_dsl)]
fn h(x: i64, y: i64, z: i64) -> u64 {
    (x ^ y ^ z) as u64
}

fn main() {
    let _ = h(1, 2, 3);
}
