//! The contact lists' options of a run: `--skin-over-radius`, the adaptive skin
//! (`--max-skin-over-radius`) and `--contact-capacity`, checked and turned into the simulation's
//! options.

use dem_runtime::{
    AdaptiveSkin, Checkpoint, DEFAULT_SKIN_OVER_RADIUS, MAX_CONTACT_CAPACITY, MIN_SKIN_OVER_RADIUS,
    Method, Result, Scene, SearchOptions, SimulationOptions,
};

use super::RunArgs;
use super::prepare::{invalid, num};

/// The largest `--skin-over-radius`: beyond it the lists hold more pairs than any run needs.
const MAX_SKIN_OVER_RADIUS: f64 = 10.0;

/// The default `--max-skin-over-radius` with the IGM: ten times the default skin. On an H200 the
/// running 3.24 M avalanche widened its skin to 0.8 radii with it and ran 1.53 times faster in
/// f64, 1.82 times in mixed precision; on an H100 the 4.24 M one ran 1.17 times faster in mixed
/// and 2.5 % slower in f64 (docs/benchmarks.md, session 16).
pub(crate) const DEFAULT_MAX_SKIN_OVER_RADIUS: f64 = 2.0;

/// `--skin-over-radius` and `--max-skin-over-radius` within their ranges.
pub(crate) fn check_skin_numbers(r: &RunArgs) -> Result<()> {
    if let Some(f) = r.skin_over_radius
        && !(f == 0.0 || (MIN_SKIN_OVER_RADIUS..=MAX_SKIN_OVER_RADIUS).contains(&f))
    {
        return Err(invalid(
            "--skin-over-radius",
            num(f),
            format!(
                "must be 0 (rebuild every step) or from {} to {MAX_SKIN_OVER_RADIUS} (a \
                     fraction of the smallest radius)",
                MIN_SKIN_OVER_RADIUS
            ),
        ));
    }
    if let Some(f) = r.max_skin_over_radius {
        let skin = r.skin_over_radius.unwrap_or(DEFAULT_SKIN_OVER_RADIUS);
        if !(skin > 0.0 && (skin..=MAX_SKIN_OVER_RADIUS).contains(&f)) {
            return Err(invalid(
                "--max-skin-over-radius",
                num(f),
                if skin > 0.0 {
                    format!(
                        "must be from the skin's fraction, {}, to {MAX_SKIN_OVER_RADIUS}",
                        num(skin)
                    )
                } else {
                    "needs a skin above 0 (--skin-over-radius is 0)".to_string()
                },
            ));
        }
    }
    Ok(())
}

/// `--contact-capacity` within 1 to [`MAX_CONTACT_CAPACITY`], and at least `checkpoint`'s
/// capacity for a continued run.
pub(crate) fn check_contact_capacity(r: &RunArgs, checkpoint: Option<&Checkpoint>) -> Result<()> {
    let Some(capacity) = r.contact_capacity else {
        return Ok(());
    };
    if !(1..=MAX_CONTACT_CAPACITY).contains(&capacity) {
        return Err(invalid(
            "--contact-capacity",
            capacity.to_string(),
            format!("must be from 1 to {MAX_CONTACT_CAPACITY} partners per particle"),
        ));
    }
    if let Some(c) = checkpoint
        && capacity < c.contact_capacity
    {
        return Err(invalid(
            "--contact-capacity",
            capacity.to_string(),
            format!(
                "must be at least the checkpoint's, {}, whose lists it holds",
                c.contact_capacity
            ),
        ));
    }
    Ok(())
}

/// The contact capacity: `--contact-capacity`, else `checkpoint`'s for a continued run (else
/// the default the options have).
pub(crate) fn set_contact_capacity(
    r: &RunArgs,
    checkpoint: Option<&Checkpoint>,
    options: &mut SimulationOptions,
) {
    if let Some(capacity) = r
        .contact_capacity
        .or(checkpoint.map(|c| c.contact_capacity))
    {
        options.search.contact_capacity = capacity;
    }
}

/// The skin of `--skin-over-radius` (a fraction of `scene`'s smallest radius) into `search`.
pub(crate) fn set_skin(r: &RunArgs, scene: &Scene, search: &mut SearchOptions) {
    if let Some(f) = r.skin_over_radius {
        search.skin = Some(f * scene.min_radius());
    }
}

/// The adaptive skin of `--max-skin-over-radius` into `options`, by default
/// [`DEFAULT_MAX_SKIN_OVER_RADIUS`] with the IGM, whose cells follow the skin (the UGM's grid
/// would be laid out for the largest); none where the skin is 0 or wider than the default. Says
/// so in `notes`.
pub(crate) fn set_adaptive_skin(
    r: &RunArgs,
    scene: &Scene,
    options: &mut SimulationOptions,
    notes: &mut Vec<String>,
) {
    let skin_over_radius = options
        .search
        .skin
        .map_or(DEFAULT_SKIN_OVER_RADIUS, |s| s / scene.min_radius());
    let max_skin_over_radius = r.max_skin_over_radius.or_else(|| {
        (matches!(options.search.method, Method::Igm { .. })
            && skin_over_radius > 0.0
            && skin_over_radius < DEFAULT_MAX_SKIN_OVER_RADIUS)
            .then_some(DEFAULT_MAX_SKIN_OVER_RADIUS)
    });
    if let Some(f) = max_skin_over_radius {
        options.adaptive_skin = Some(AdaptiveSkin::up_to(f * scene.min_radius()));
        notes.push(format!(
            "skin {} of the smallest radius, adaptive up to {} (--max-skin-over-radius)",
            num(skin_over_radius),
            num(f)
        ));
    }
}
