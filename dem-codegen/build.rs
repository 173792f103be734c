//! Translates the DSL functions of this crate: the built-in cell hashes
//! (`src/builtin_hashes.dsl.rs`) and the fixtures of the unit tests (`src/test_functions.dsl.rs`)
//! are written in the kernel DSL, with `#[hash]` and `#[kernel]` attributes, and expanded here
//! with `dem_dsl::expand_file` (what `#[dem::hash]` does, naming the types `crate::dsl`) into
//! `$OUT_DIR`, where `src/hash.rs` and `src/lib.rs` include them. dem-codegen thereby keeps its
//! hashes in the DSL without depending on the proc-macro crate dem-macros.

use std::path::PathBuf;
use std::process::ExitCode;

use proc_macro2::{Delimiter, Spacing, TokenStream, TokenTree};

/// The DSL sources and the names of their expansions in `$OUT_DIR`.
const FILES: [(&str, &str); 2] = [
    ("src/builtin_hashes.dsl.rs", "builtin_hashes.rs"),
    ("src/test_functions.dsl.rs", "test_functions.rs"),
];

fn expand(source: &str, target: &str) -> Result<(), String> {
    let out = std::env::var_os("OUT_DIR").ok_or("OUT_DIR is not set")?;
    let text = std::fs::read_to_string(source).map_err(|e| format!("{source}: {e}"))?;
    let attr: TokenStream = "crate = crate::dsl"
        .parse()
        .map_err(|e| format!("the crate path: {e}"))?;
    let tokens = dem_dsl::expand_file(&text, attr).map_err(|e| format!("{source}: {e}"))?;
    let target = PathBuf::from(out).join(target);
    let mut text = String::new();
    write_tokens(tokens, &mut text);
    std::fs::write(&target, text).map_err(|e| format!("{}: {e}", target.display()))
}

/// The tokens as source text with a line break after each `;` and each `{ .. }` block: the
/// expansion reads, and lints, like code written by hand (clippy's `possible_missing_else` would
/// take `} if` on one line for a missing `else`).
fn write_tokens(tokens: TokenStream, out: &mut String) {
    for token in tokens {
        match token {
            TokenTree::Group(group) => {
                let (open, close) = match group.delimiter() {
                    Delimiter::Parenthesis => ("(", ") "),
                    Delimiter::Brace => ("{\n", "}\n"),
                    Delimiter::Bracket => ("[", "] "),
                    Delimiter::None => ("", " "),
                };
                out.push_str(open);
                write_tokens(group.stream(), out);
                out.push_str(close);
            }
            TokenTree::Punct(punct) => {
                out.push(punct.as_char());
                match (punct.spacing(), punct.as_char()) {
                    (Spacing::Joint, _) => {}
                    (Spacing::Alone, ';') => out.push('\n'),
                    (Spacing::Alone, _) => out.push(' '),
                }
            }
            TokenTree::Ident(ident) => {
                out.push_str(&ident.to_string());
                out.push(' ');
            }
            TokenTree::Literal(literal) => {
                out.push_str(&literal.to_string());
                out.push(' ');
            }
        }
    }
}

fn main() -> ExitCode {
    for (source, target) in FILES {
        println!("cargo:rerun-if-changed={source}");
        if let Err(e) = expand(source, target) {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}
