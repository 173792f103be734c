// A hash maps (i64, i64, i64) to u64.
#[dem_macros::hash(crate = ::dem_dsl)]
fn small(x: i32, y: i32, z: i32) -> u64 {
    (x + y + z) as u64
}

fn main() {}
