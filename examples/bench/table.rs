//! A table of results written as CSV, JSON and a Markdown table.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use dem::runtime::write_atomically;

/// One cell.
#[derive(Debug, Clone)]
pub enum Value {
    /// Text.
    Text(String),
    /// A number, printed with `digits` significant digits in Markdown.
    Num(f64),
    /// An integer.
    Int(u64),
    /// Yes or no.
    Bool(bool),
}

impl From<&str> for Value {
    fn from(s: &str) -> Value {
        Value::Text(s.to_string())
    }
}
impl From<String> for Value {
    fn from(s: String) -> Value {
        Value::Text(s)
    }
}
impl From<f64> for Value {
    fn from(v: f64) -> Value {
        Value::Num(v)
    }
}
impl From<u64> for Value {
    fn from(v: u64) -> Value {
        Value::Int(v)
    }
}
impl From<usize> for Value {
    fn from(v: usize) -> Value {
        Value::Int(v as u64)
    }
}
impl From<bool> for Value {
    fn from(v: bool) -> Value {
        Value::Bool(v)
    }
}

impl Value {
    fn csv(&self) -> String {
        match self {
            Value::Text(s) => {
                if s.contains([',', '"']) {
                    format!("\"{}\"", s.replace('"', "\"\""))
                } else {
                    s.clone()
                }
            }
            Value::Num(v) => format!("{v:e}"),
            Value::Int(v) => v.to_string(),
            Value::Bool(b) => b.to_string(),
        }
    }

    fn json(&self) -> String {
        match self {
            Value::Text(s) => format!("{s:?}"),
            Value::Num(v) if v.is_finite() => format!("{v:e}"),
            Value::Num(_) => "null".into(),
            Value::Int(v) => v.to_string(),
            Value::Bool(b) => b.to_string(),
        }
    }

    fn markdown(&self) -> String {
        match self {
            Value::Text(s) => s.clone(),
            Value::Num(v) => significant(*v, 3),
            Value::Int(v) => v.to_string(),
            Value::Bool(b) => (if *b { "yes" } else { "no" }).into(),
        }
    }

    /// The number in this cell, if any.
    pub fn number(&self) -> Option<f64> {
        match self {
            Value::Num(v) => Some(*v),
            Value::Int(v) => Some(*v as f64),
            _ => None,
        }
    }
}

/// `v` with `digits` significant digits, in plain or scientific notation.
pub fn significant(v: f64, digits: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let magnitude = v.abs().log10().floor() as i32;
    if !(-3..6).contains(&magnitude) {
        return format!("{v:.*e}", digits - 1);
    }
    let decimals = (digits as i32 - 1 - magnitude).max(0) as usize;
    format!("{v:.decimals$}")
}

/// Columns and rows.
#[derive(Debug, Clone, Default)]
pub struct Table {
    /// Column names.
    pub columns: Vec<String>,
    /// Rows, one value per column.
    pub rows: Vec<Vec<Value>>,
}

impl Table {
    /// A table with these columns.
    pub fn new(columns: &[&str]) -> Table {
        Table {
            columns: columns.iter().map(|c| c.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// Adds a row (one value per column).
    pub fn push(&mut self, row: Vec<Value>) {
        assert_eq!(row.len(), self.columns.len(), "row of {:?}", self.columns);
        self.rows.push(row);
    }

    /// The values of `column` in row order.
    pub fn column(&self, column: &str) -> Vec<&Value> {
        let k = self
            .columns
            .iter()
            .position(|c| c == column)
            .unwrap_or_else(|| panic!("no column {column}"));
        self.rows.iter().map(|r| &r[k]).collect()
    }

    /// CSV text.
    pub fn csv(&self) -> String {
        let mut s = self.columns.join(",");
        s.push('\n');
        for r in &self.rows {
            s.push_str(&r.iter().map(Value::csv).collect::<Vec<_>>().join(","));
            s.push('\n');
        }
        s
    }

    /// JSON: an array of objects, with `meta` as the first member of a wrapper object.
    pub fn json(&self, meta: &[(&str, String)]) -> String {
        let mut s = String::from("{\n");
        for (k, v) in meta {
            let _ = writeln!(s, "  {k:?}: {v:?},");
        }
        s.push_str("  \"rows\": [\n");
        for (i, r) in self.rows.iter().enumerate() {
            let fields: Vec<String> = self
                .columns
                .iter()
                .zip(r)
                .map(|(c, v)| format!("{c:?}: {}", v.json()))
                .collect();
            let comma = if i + 1 < self.rows.len() { "," } else { "" };
            let _ = writeln!(s, "    {{{}}}{comma}", fields.join(", "));
        }
        s.push_str("  ]\n}\n");
        s
    }

    /// A Markdown table.
    pub fn markdown(&self) -> String {
        let mut s = format!("| {} |\n", self.columns.join(" | "));
        let _ = writeln!(s, "|{}", " --- |".repeat(self.columns.len()));
        for r in &self.rows {
            let _ = writeln!(
                s,
                "| {} |",
                r.iter()
                    .map(Value::markdown)
                    .collect::<Vec<_>>()
                    .join(" | ")
            );
        }
        s
    }

    /// Writes `<stem>.csv` and `<stem>.json` in `dir`.
    pub fn write(&self, dir: &Path, stem: &str, meta: &[(&str, String)]) -> Result<()> {
        write_atomically(&dir.join(format!("{stem}.csv")), self.csv().as_bytes())?;
        write_atomically(
            &dir.join(format!("{stem}.json")),
            self.json(meta).as_bytes(),
        )?;
        Ok(())
    }
}
