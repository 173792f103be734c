// The DSL's only loop is `for i in a..b`.
#[dem_macros::kernel(crate = ::dem_dsl)]
fn count(n: u32) -> u32 {
    let mut k = 0;
    while k < n {
        k += 1;
    }
    k
}

fn main() {}
