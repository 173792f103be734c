//! What each scenario's options ask for: the hopper fill's lattice, the avalanche's block, the
//! checkpoint a run continues or a discharge starts from, each checked, as a [`Request`] that
//! [`plan`] turns into a [`Prepared`] run.

use std::path::Path;

use dem_runtime::{Checkpoint, HostMemory, Result};

use super::prepare::{
    Prepared, Request, Scenario, Source, invalid, num, plan, read_checkpoint, sig,
};
use super::{AvalancheCli, DischargeArgs, FillArgs, RunArgs};
use crate::scenarios::{avalanche, check_output, hopper, run_files};

/// Largest lattice side of the hopper fill: 1290³ is the largest cube of at most
/// [`dem_runtime::MAX_PARTICLES`] particles.
const MAX_FILL_SIDE: usize = 1290;

/// The radius and lattice side of the fill, and the options that chose them, as typed.
fn fill_lattice(a: &FillArgs) -> Result<(f64, usize, String)> {
    match (a.size, a.radius, a.count) {
        (Some(level), _, _) => match hopper::PAPER_SIZES.get(level.wrapping_sub(1)) {
            Some(&(_, r)) => Ok((r, hopper::lattice_side(r), format!("--size {level}"))),
            None => Err(invalid(
                "--size",
                level,
                "the paper's levels are 1 to 5 (117 649 to 3 723 875 particles)",
            )),
        },
        (None, Some(r), _) => {
            if !(r > 0.0 && r < 0.25) {
                return Err(invalid("--radius", num(r), "must be in (0, 0.25) m"));
            }
            let side = (0.995 / (2.0 * r)).floor();
            if side.is_nan() || side > MAX_FILL_SIDE as f64 {
                return Err(invalid(
                    "--radius",
                    num(r),
                    format!(
                        "a lattice of {}³ = {:.3e} particles: at most {} (particle ids \
                         are 32-bit on the device), a radius of at least {:.4e} m",
                        num(side),
                        side.powi(3),
                        dem_runtime::MAX_PARTICLES,
                        0.995 / (2.0 * MAX_FILL_SIDE as f64)
                    ),
                ));
            }
            Ok((r, hopper::lattice_side(r), format!("--radius {}", num(r))))
        }
        (None, None, Some(n)) => {
            let side = (n as f64).cbrt().round();
            if side < 2.0 {
                return Err(invalid(
                    "--count",
                    n,
                    "at least 8 particles (a 2 × 2 × 2 lattice)",
                ));
            }
            if side > MAX_FILL_SIDE as f64 {
                return Err(invalid(
                    "--count",
                    n,
                    format!(
                        "at most {} particles (particle ids are 32-bit on the device; the \
                         largest lattice is {MAX_FILL_SIDE}³)",
                        dem_runtime::MAX_PARTICLES
                    ),
                ));
            }
            let side = side as usize;
            Ok((0.995 / (2.0 * side as f64), side, format!("--count {n}")))
        }
        (None, None, None) => {
            let r = hopper::PAPER_SIZES[0].1;
            Ok((
                r,
                hopper::lattice_side(r),
                "the default size (--size 1)".into(),
            ))
        }
    }
}

/// The scene options given (`--size 2`), for the conflict with a resumed checkpoint.
fn typed_scene_option(
    size: Option<usize>,
    radius: Option<f64>,
    count: Option<usize>,
) -> Option<(&'static str, String)> {
    match (size, radius, count) {
        (Some(s), _, _) => Some(("--size", s.to_string())),
        (None, Some(r), _) => Some(("--radius", num(r))),
        (None, None, Some(n)) => Some(("--count", n.to_string())),
        (None, None, None) => None,
    }
}

/// Refuses scene options that ask for another scene than the resumed checkpoint's.
fn check_same_scene(
    typed: Option<(&'static str, String)>,
    asked: (usize, f64),
    path: &Path,
    checkpoint: &Checkpoint,
) -> Result<()> {
    let Some((option, value)) = typed else {
        return Ok(());
    };
    let (n, r) = (
        checkpoint.scene.particles.len(),
        checkpoint.scene.max_radius(),
    );
    if asked.0 == n && (asked.1 - r).abs() <= 1e-6 * r {
        return Ok(());
    }
    Err(invalid(
        option,
        value,
        format!(
            "asks for {} particles of radius {} m, but the checkpoint {} holds {n} of radius {} m, \
             and a resumed run continues its scene: leave {option} out (or start a new run in \
             another --out)",
            asked.0,
            sig(asked.1),
            path.display(),
            sig(r)
        ),
    ))
}

/// Checks `--out` for a run of `scenario` ([`check_output`]); a run that continues the
/// checkpoint `continued` (its option and path) may append only to that checkpoint's own series:
/// an `--out` holding another run of the series is refused.
fn check_folder(
    r: &super::RunArgs,
    scenario: Scenario,
    continued: Option<(&'static str, &Path)>,
) -> Result<()> {
    let name = scenario.name();
    check_output(&r.out, name, continued.is_some(), r.overwrite)?;
    let Some((option, path)) = continued else {
        return Ok(());
    };
    if !path.is_file() {
        // Reading it says what is wrong.
        return Ok(());
    }
    let files = run_files(&r.out, name)?;
    if files.is_empty() {
        return Ok(());
    }
    let own = r.out.join(format!("{name}.ckpt"));
    let same = match (std::fs::canonicalize(path), std::fs::canonicalize(&own)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        return Ok(());
    }
    Err(invalid(
        option,
        path.display(),
        format!(
            "the run continues this checkpoint's series, but --out {} holds another {name} run \
             ({} files) that it would be mixed with: give --out the checkpoint's folder, or a \
             new one",
            r.out.display(),
            files.len()
        ),
    ))
}

/// `hopper fill`.
impl<'a> Request<'a> {
    /// A `--resume` of the checkpoint `c` read from `path`: it continues the checkpoint's run.
    fn resumed(
        scenario: Scenario,
        run: &'a RunArgs,
        c: Checkpoint,
        path: &'a Path,
        end: (f64, &'static str, f64),
    ) -> Request<'a> {
        Request {
            scenario,
            run,
            particles: c.scene.particles.len(),
            sized_by: format!("--resume {}", path.display()),
            source: Source::Checkpoint(Box::new(c)),
            from: Some(("--resume", path)),
            continues: true,
            end,
            notes: Vec::new(),
            asked: None,
        }
    }
}

pub(crate) fn fill(a: &FillArgs, host: &HostMemory) -> Result<Prepared> {
    let r = &a.run;
    let scenario = Scenario::Fill;
    r.check_numbers(scenario)?;
    check_folder(r, scenario, r.resume.as_deref().map(|p| ("--resume", p)))?;
    let end = (a.end_time, "--end-time", a.end_time);
    let request = match &r.resume {
        Some(path) => {
            let c = read_checkpoint("--resume", path)?;
            if c.scene.walls != scenario.walls() {
                return Err(invalid(
                    "--resume",
                    path.display(),
                    "is not a hopper fill's checkpoint (its walls differ); a discharge \
                     continues with `hopper discharge --from <its checkpoint>`",
                ));
            }
            let typed = typed_scene_option(a.size, a.radius, a.count);
            if typed.is_some() {
                let (radius, side, _) = fill_lattice(a)?;
                let asked = hopper::lattice_count(side).unwrap_or(usize::MAX);
                check_same_scene(typed, (asked, radius), path, &c)?;
            }
            Request::resumed(scenario, r, c, path, end)
        }
        None => {
            let (radius, side, sized_by) = fill_lattice(a)?;
            let n = hopper::lattice_count(side).unwrap_or(0);
            let mut notes = Vec::new();
            if let Some(asked) = a.count
                && asked != n
            {
                notes.push(format!(
                    "--count {asked}: {n} particles, a {side}³ lattice of radius {radius:.5} m"
                ));
            }
            Request {
                scenario,
                run: r,
                source: Source::Fill { radius, side },
                from: None,
                continues: false,
                particles: n,
                sized_by,
                end,
                notes,
                asked: None,
            }
        }
    };
    plan(host, request)
}

/// `hopper discharge`.
pub(crate) fn discharge(a: &DischargeArgs, host: &HostMemory) -> Result<Prepared> {
    let r = &a.run;
    let scenario = Scenario::Discharge;
    r.check_numbers(scenario)?;
    if let Some(path) = &r.resume {
        return Err(invalid(
            "--resume",
            path.display(),
            "a discharge continues with --from: give it the discharge's own checkpoint \
             (<out>/discharge.ckpt)",
        ));
    }
    if !(a.duration > 0.0 && a.duration.is_finite()) {
        return Err(invalid(
            "--duration",
            num(a.duration),
            "must be a positive time in s",
        ));
    }
    let mut c = read_checkpoint("--from", &a.from)?;
    // A fill's state (the gate is removed) or a discharge's (it continues).
    let continues = c.scene.walls == hopper::discharge_walls();
    if c.scene.walls == hopper::hopper_walls() {
        c.scene.walls = hopper::discharge_walls();
    } else if !continues {
        return Err(invalid(
            "--from",
            a.from.display(),
            "is not a hopper fill's or discharge's checkpoint (its walls differ)",
        ));
    }
    if continues && r.overwrite {
        return Err(invalid(
            "--overwrite",
            "",
            format!(
                "--from {} is a discharge's checkpoint, which this run continues, appending to \
                 its series in --out; start from the fill's checkpoint to discharge afresh",
                a.from.display()
            ),
        ));
    }
    check_folder(
        r,
        scenario,
        continues.then_some(("--from", a.from.as_path())),
    )?;
    let start = c.time();
    let request = Request {
        scenario,
        run: r,
        particles: c.scene.particles.len(),
        sized_by: format!("--from {}", a.from.display()),
        source: Source::Checkpoint(Box::new(c)),
        from: Some(("--from", &a.from)),
        continues,
        end: (start + a.duration, "--duration", a.duration),
        notes: Vec::new(),
        asked: None,
    };
    plan(host, request)
}

/// The avalanche's count and radius, and the options that chose them, as typed.
fn avalanche_block(a: &AvalancheCli) -> Result<(usize, f64, String)> {
    let (count, radius, sized_by) = match a.size {
        Some(level) => match avalanche::PAPER_SIZES.get(level.wrapping_sub(1)) {
            Some(&(n, r)) => (n, r, format!("--size {level}")),
            None => {
                return Err(invalid(
                    "--size",
                    level,
                    "the paper's levels are 1 to 6 (108 640 to 4 241 517 particles)",
                ));
            }
        },
        None => {
            let count = a.count.unwrap_or(5000);
            let radius = a.radius.unwrap_or(0.1);
            let text = |name: &str, typed: bool, v: String| {
                if typed {
                    format!("--{name} {v}")
                } else {
                    format!("--{name} {v} (the default)")
                }
            };
            (
                count,
                radius,
                format!(
                    "{} {}",
                    text("count", a.count.is_some(), count.to_string()),
                    text("radius", a.radius.is_some(), num(radius))
                ),
            )
        }
    };
    if !(radius > 0.0 && radius < 1.0) {
        return Err(invalid("--radius", num(radius), "must be in (0, 1) m"));
    }
    if count == 0 {
        return Err(invalid("--count", count, "at least 1 particle"));
    }
    if count > dem_runtime::MAX_PARTICLES {
        return Err(invalid(
            "--count",
            count,
            format!(
                "at most {} particles (particle ids are 32-bit on the device)",
                dem_runtime::MAX_PARTICLES
            ),
        ));
    }
    // The option to blame for a block that does not fit: the one typed (the count first).
    let (option, value) = match (a.count, a.radius) {
        (Some(n), _) if a.size.is_none() => ("--count", n.to_string()),
        (None, Some(r)) if a.size.is_none() => ("--radius", num(r)),
        _ => ("--count", count.to_string()),
    };
    if !avalanche::block_fits(count, radius) {
        let (along, across, deep) = avalanche::block_lattice(count, radius);
        let d = 2.0 * radius;
        return Err(invalid(
            option,
            value,
            format!(
                "with {sized_by}, the released block of {along} × {across} × {deep} particles is \
                 {:.1} m long and {:.1} m wide: it must fit the chute (less than {} m wide and {} \
                 m long); use fewer or smaller particles",
                along as f64 * d,
                across as f64 * d,
                avalanche::CHUTE_WIDTH,
                avalanche::SLOPE_LENGTH / 2.0
            ),
        ));
    }
    if avalanche::block_count(count, radius).is_none() {
        return Err(invalid(option, value, {
            let (along, across, deep) = avalanche::block_lattice(count, radius);
            format!(
                "with {sized_by}, the released block of {along} × {across} × {deep} \
                     particles holds more than {} (particle ids are 32-bit on the device)",
                dem_runtime::MAX_PARTICLES
            )
        }));
    }
    Ok((count, radius, sized_by))
}

/// The avalanche.
pub(crate) fn avalanche(a: &AvalancheCli, host: &HostMemory) -> Result<Prepared> {
    let r = &a.run;
    let scenario = Scenario::Avalanche;
    r.check_numbers(scenario)?;
    check_folder(r, scenario, r.resume.as_deref().map(|p| ("--resume", p)))?;
    let end = (a.end_time, "--end-time", a.end_time);
    let request = match &r.resume {
        Some(path) => {
            let c = read_checkpoint("--resume", path)?;
            if c.scene.walls != scenario.walls() {
                return Err(invalid(
                    "--resume",
                    path.display(),
                    "is not an avalanche's checkpoint (its walls differ)",
                ));
            }
            let typed = typed_scene_option(a.size, a.radius, a.count);
            if typed.is_some() {
                let (count, radius, _) = avalanche_block(a)?;
                let asked = avalanche::block_count(count, radius).unwrap_or(usize::MAX);
                check_same_scene(typed, (asked, radius), path, &c)?;
            }
            Request::resumed(scenario, r, c, path, end)
        }
        None => {
            let (count, radius, sized_by) = avalanche_block(a)?;
            let n = avalanche::block_count(count, radius).unwrap_or(0);
            Request {
                scenario,
                run: r,
                source: Source::Avalanche { count, radius },
                from: None,
                continues: false,
                particles: n,
                sized_by,
                end,
                notes: Vec::new(),
                asked: Some(count),
            }
        }
    };
    plan(host, request)
}
