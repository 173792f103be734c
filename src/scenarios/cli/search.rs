//! The contact-search options of a run: typed, taken from the checkpoint a run continues, or
//! the defaults (IGM, Morton, S5, f64), and refused where they contradict each other or the
//! checkpoint's recorded search.

use std::path::Path;

use dem_runtime::{
    Checkpoint, HashFunction, Method, Precision, Result, SearchOptions, SearchPlan, SearchRecord,
    TableSize, uniform_wrap_for_box,
};

use super::prepare::{Scenario, invalid, refused};
use super::{HashArg, MethodArg, PrecisionArg, RunArgs};

pub(crate) fn parse_table(text: &str) -> Result<TableSize> {
    let bad = |problem: &str| invalid("--table", text, problem);
    match text.to_ascii_lowercase().as_str() {
        "s1" => Ok(TableSize::S1),
        "s2" => Ok(TableSize::S2),
        "s5" => Ok(TableSize::S5),
        n => match n.parse::<u32>() {
            Ok(0) => Err(bad("the table needs at least 1 bucket")),
            Ok(b) if b > i32::MAX as u32 => Err(bad("at most 2147483647 buckets")),
            Ok(b) => Ok(TableSize::Explicit(b)),
            Err(_) => Err(bad(
                "expected s1, s2, s5 or a number of buckets (1 to 2147483647)",
            )),
        },
    }
}

fn precision(p: PrecisionArg) -> Precision {
    match p {
        PrecisionArg::F32 => Precision::F32,
        PrecisionArg::F64 => Precision::F64,
        PrecisionArg::Mixed => Precision::Mixed,
    }
}

/// A checkpoint a run continues or starts from, and the option that named it.
pub(crate) struct Continued<'a> {
    pub(crate) option: &'static str,
    pub(crate) path: &'a Path,
    pub(crate) checkpoint: &'a Checkpoint,
    /// Whether the run continues the checkpoint's own run, and so its contact search (a
    /// discharge from a fill's state starts a new one).
    pub(crate) keeps_search: bool,
}

/// The search options: typed, else the continued checkpoint's, else the defaults (IGM, Morton,
/// S5, f64); refused when they contradict each other or the checkpoint's recorded search.
pub(crate) fn search_options(
    r: &RunArgs,
    continued: Option<&Continued<'_>>,
    scenario: Scenario,
    cell: f64,
    particles: usize,
    sized_by: &str,
    notes: &mut Vec<String>,
) -> Result<SearchOptions> {
    let recorded = continued
        .filter(|c| c.keeps_search)
        .and_then(|c| c.checkpoint.search.as_ref());
    let method = match (r.method, recorded) {
        (Some(m), _) => m,
        (None, Some(SearchRecord::Ugm { .. })) => MethodArg::Ugm,
        _ => MethodArg::Igm,
    };
    if method == MethodArg::Ugm {
        let ugm_has_none = |option: &str, value: &str| {
            invalid(
                option,
                value,
                format!(
                    "is an option of the IGM; the uniform grid (--method ugm) has no {}: leave {option} out",
                    if option == "--hash" {
                        "hash function"
                    } else {
                        "hash table"
                    }
                ),
            )
        };
        if let Some(h) = r.hash {
            return Err(ugm_has_none("--hash", h.typed()));
        }
        if let Some(t) = &r.table {
            return Err(ugm_has_none("--table", t));
        }
    }
    let precision = match (r.precision, continued) {
        (Some(p), Some(c)) if precision(p) != c.checkpoint.precision => {
            return Err(invalid(
                "--precision",
                precision(p).name(),
                format!(
                    "the checkpoint {} holds a state in {}, and a run from a checkpoint keeps its \
                     precision: leave --precision out",
                    c.path.display(),
                    c.checkpoint.precision.name()
                ),
            ));
        }
        (Some(p), _) => precision(p),
        (None, Some(c)) => c.checkpoint.precision,
        (None, None) => Precision::F64,
    };
    let (lo, hi) = scenario.domain();
    let mut options = match method {
        // A particle that leaves the domain is an error: widen the grid by a cell.
        MethodArg::Ugm => SearchOptions::ugm(lo.map(|v| v - cell), hi.map(|v| v + cell)),
        MethodArg::Igm => {
            let hash = match (r.hash, recorded) {
                (Some(h), _) => h,
                (None, Some(SearchRecord::Igm { hash, .. })) => HashArg::ALL
                    .into_iter()
                    .find(|h| h.runtime_name() == hash)
                    .ok_or_else(|| {
                        invalid(
                            continued.map_or("--resume", |c| c.option),
                            continued.map_or(String::new(), |c| c.path.display().to_string()),
                            format!(
                                "its run used the hash function {hash}, which this program does \
                                 not have: choose one with --hash"
                            ),
                        )
                    })?,
                _ => HashArg::Morton,
            };
            let table = match (&r.table, recorded) {
                (Some(t), _) => parse_table(t)?,
                (None, Some(SearchRecord::Igm { table_size, .. })) => {
                    TableSize::Explicit(*table_size)
                }
                _ => TableSize::S5,
            };
            SearchOptions::igm(
                match hash {
                    HashArg::Uniform => HashFunction::Uniform {
                        wrap: uniform_wrap_for_box(lo, hi, cell),
                    },
                    HashArg::Morton => HashFunction::Morton,
                    HashArg::UniversalCw => HashFunction::UniversalCarterWegman,
                    HashArg::UniversalTeschner => HashFunction::UniversalTeschner,
                },
                table,
            )
        }
    };
    options.precision = precision;
    let plan = SearchPlan::for_simulation(&options, particles, 0.5 * cell)
        .map_err(|e| refused(format!("{} with {sized_by}", search_text(r, &options)), e))?;
    let mine = SearchRecord::of(&plan.spec.method);
    if let Some(c) = continued.filter(|c| c.keeps_search) {
        match recorded {
            Some(rec) if *rec != mine => {
                // Name the first option that differs.
                let (option, value) = match (rec, &mine, r.method, r.hash) {
                    (SearchRecord::Igm { .. }, SearchRecord::Ugm { .. }, _, _)
                    | (SearchRecord::Ugm { .. }, SearchRecord::Igm { .. }, _, _) => {
                        ("--method", format!("{:?}", method).to_lowercase())
                    }
                    (
                        SearchRecord::Igm { hash: a, .. },
                        SearchRecord::Igm { hash: b, .. },
                        _,
                        h,
                    ) if a != b => ("--hash", h.map_or(b.clone(), |h| h.typed().to_string())),
                    _ => ("--table", r.table.clone().unwrap_or_default()),
                };
                return Err(invalid(
                    option,
                    value,
                    format!(
                        "the checkpoint {} was written by a run with the {rec}, and a continued \
                         run keeps its contact search (this one would use the {mine}): leave \
                         --method, --hash and --table out",
                        c.path.display()
                    ),
                ));
            }
            Some(rec) => notes.push(format!(
                "contact search from the checkpoint: {rec}, {}",
                precision.name()
            )),
            None => notes.push(format!(
                "the checkpoint {} (format version 1) does not record its contact search: this \
                 run uses the {mine}, {}",
                c.path.display(),
                precision.name()
            )),
        }
    }
    Ok(options)
}

/// The contact-search options as typed (empty when none was).
pub(crate) fn typed_search(r: &RunArgs) -> String {
    let mut parts = Vec::new();
    if let Some(m) = r.method {
        parts.push(format!(
            "--method {}",
            if m == MethodArg::Ugm { "ugm" } else { "igm" }
        ));
    }
    if let Some(h) = r.hash {
        parts.push(format!("--hash {}", h.typed()));
    }
    if let Some(t) = &r.table {
        parts.push(format!("--table {t}"));
    }
    if let Some(p) = r.precision {
        parts.push(format!("--precision {}", precision(p).name()));
    }
    parts.join(" ")
}

/// The contact-search options as typed, or what they default to, for errors.
pub(crate) fn search_text(r: &RunArgs, options: &SearchOptions) -> String {
    let typed = typed_search(r);
    if !typed.is_empty() {
        return typed;
    }
    match options.method {
        Method::Ugm { .. } => "the checkpoint's --method ugm".into(),
        Method::Igm { .. } => "--table s5 (the default)".into(),
    }
}
