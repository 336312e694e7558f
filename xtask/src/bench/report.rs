//! Report entries, the table, and the JSON form.

use serde_json::{Map, Value, json};

/// Which way a target points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Bound {
    /// The value must be at most the target.
    AtMost,
    /// The value must be at least the target.
    AtLeast,
}

/// A target a value is judged against.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Target {
    pub bound: Bound,
    pub value: f64,
    /// `false` when this run cannot be compared with the target (e.g. a shortened scene
    /// under `--quick`): the target is shown, not judged.
    pub judged: bool,
}

impl Target {
    pub(super) fn at_most(value: f64) -> Self {
        Self { bound: Bound::AtMost, value, judged: true }
    }

    pub(super) fn at_least(value: f64) -> Self {
        Self { bound: Bound::AtLeast, value, judged: true }
    }

    /// How far the value is from the target, as a factor: `value / target` for an upper
    /// bound, `target / value` for a lower bound. At most 1 passes; 3 means three times
    /// too slow.
    pub(super) fn ratio(&self, value: f64) -> f64 {
        match self.bound {
            Bound::AtMost => value / self.value,
            Bound::AtLeast => self.value / value,
        }
    }

    pub(super) fn passes(&self, value: f64) -> bool {
        self.ratio(value) <= 1.0
    }

    fn text(&self, unit: &str) -> String {
        let op = match self.bound {
            Bound::AtMost => "<=",
            Bound::AtLeast => ">=",
        };
        format!("{op} {}", fmt_value(self.value, unit))
    }
}

/// How a result compares with the machine's limits, measured in the same run.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum VsLimit {
    /// A rate as a fraction of a limit rate (`what` names the limit).
    Fraction { value: f64, what: &'static str },
    /// A time as the number of five-point stencil sweeps over the same cells that take
    /// as long.
    Sweeps(f64),
}

/// One line of the report.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Entry {
    /// Stable name (see docs/bench.md).
    pub name: String,
    /// `None` where nothing was measured (e.g. a property proven by a test).
    pub value: Option<f64>,
    pub unit: &'static str,
    pub target: Option<Target>,
    pub vs_limit: Option<VsLimit>,
    /// Estimated rather than measured.
    pub estimated: bool,
    pub note: String,
    /// Further JSON fields.
    pub extra: Map<String, Value>,
}

impl Entry {
    pub(super) fn new(name: impl Into<String>, value: f64, unit: &'static str) -> Self {
        Self {
            name: name.into(),
            value: Some(value),
            unit,
            target: None,
            vs_limit: None,
            estimated: false,
            note: String::new(),
            extra: Map::new(),
        }
    }

    pub(super) fn target(mut self, t: Target) -> Self {
        self.target = Some(t);
        self
    }

    pub(super) fn vs(mut self, v: Option<VsLimit>) -> Self {
        self.vs_limit = v;
        self
    }

    pub(super) fn note(mut self, note: impl Into<String>) -> Self {
        self.note = note.into();
        self
    }

    pub(super) fn estimated(mut self) -> Self {
        self.estimated = true;
        self
    }

    pub(super) fn extra(mut self, key: &str, value: Value) -> Self {
        self.extra.insert(key.to_owned(), value);
        self
    }

    /// `Some(true)` passes, `Some(false)` misses, `None` has no judged target.
    pub(super) fn pass(&self) -> Option<bool> {
        let t = self.target.as_ref().filter(|t| t.judged)?;
        Some(t.passes(self.value?))
    }

    /// The JSON form: `name`, `value`, `unit`, then whatever applies of `target`, `pass`,
    /// `target_ratio`, `fraction_of_limit` / `limit`, `equivalent_sweeps`, `estimated`,
    /// `note`, and the extras.
    pub(super) fn to_json(&self) -> Value {
        let mut m = Map::new();
        m.insert("name".into(), json!(self.name));
        m.insert("value".into(), self.value.map_or(Value::Null, |v| json!(v)));
        m.insert("unit".into(), json!(self.unit));
        if let Some(t) = &self.target {
            m.insert("target".into(), json!(t.text(self.unit)));
            m.insert("target_value".into(), json!(t.value));
            if let (true, Some(v)) = (t.judged, self.value) {
                m.insert("pass".into(), json!(t.passes(v)));
                m.insert("target_ratio".into(), json!(t.ratio(v)));
            } else {
                m.insert("pass".into(), Value::Null);
            }
        }
        match &self.vs_limit {
            Some(VsLimit::Fraction { value, what }) => {
                m.insert("fraction_of_limit".into(), json!(value));
                m.insert("limit".into(), json!(what));
            }
            Some(VsLimit::Sweeps(s)) => {
                m.insert("equivalent_sweeps".into(), json!(s));
            }
            None => {}
        }
        if self.estimated {
            m.insert("estimated".into(), json!(true));
        }
        if !self.note.is_empty() {
            m.insert("note".into(), json!(self.note));
        }
        for (k, v) in &self.extra {
            m.insert(k.clone(), v.clone());
        }
        Value::Object(m)
    }
}

/// The entries as the JSON list of `report.json`: one object per entry, `name`, `value`
/// and `unit` first, the other fields after them in name order.
pub(super) fn to_json(entries: &[Entry]) -> String {
    let first = ["name", "value", "unit"];
    let mut out = String::from("[\n");
    for (k, e) in entries.iter().enumerate() {
        let Value::Object(m) = e.to_json() else { unreachable!("an entry is an object") };
        let keys = first.iter().copied().chain(m.keys().map(String::as_str).filter(|k| !first.contains(k)));
        let fields: Vec<String> = keys
            .filter_map(|key| {
                let v = m.get(key)?;
                Some(format!("    {}: {}", Value::from(key), serde_json::to_string(v).ok()?))
            })
            .collect();
        out += "  {\n";
        out += &fields.join(",\n");
        out += if k + 1 == entries.len() { "\n  }\n" } else { "\n  },\n" };
    }
    out += "]";
    out
}

/// Three significant digits; rates (units ending in `/s`) with k, M, G.
pub(super) fn fmt_value(v: f64, unit: &str) -> String {
    if !v.is_finite() {
        return v.to_string();
    }
    if unit.ends_with("/s") {
        for (scale, suffix) in [(1e9, " G"), (1e6, " M"), (1e3, " k")] {
            if v.abs() >= scale {
                return format!("{}{suffix}", sig3(v / scale));
            }
        }
    }
    sig3(v)
}

fn sig3(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if v.fract() == 0.0 && a < 1e6 {
        format!("{v:.0}")
    } else if a >= 1e6 {
        format!("{v:.3e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else if a >= 0.01 {
        format!("{v:.3}")
    } else {
        format!("{v:.2e}")
    }
}

fn row_cells(e: &Entry) -> Vec<String> {
    let value = e.value.map_or_else(|| "-".to_owned(), |v| fmt_value(v, e.unit));
    let value = if e.estimated { format!("~{value}") } else { value };
    let (target, pass, by) = match (&e.target, e.pass(), e.value) {
        (Some(t), Some(pass), Some(v)) => {
            (t.text(e.unit), if pass { "pass" } else { "MISS" }.to_owned(), format!("{:.2}x", t.ratio(v)))
        }
        (Some(t), _, _) => (t.text(e.unit), "-".into(), "-".into()),
        (None, _, _) => (String::new(), String::new(), String::new()),
    };
    let vs = match &e.vs_limit {
        Some(VsLimit::Fraction { value, what }) => format!("{value:.3} of {what}"),
        Some(VsLimit::Sweeps(s)) => format!("{} sweeps", sig3(*s)),
        None => String::new(),
    };
    let mut note = e.note.clone();
    if e.estimated && !note.starts_with("estimated") {
        note = format!("estimated: {note}");
    }
    vec![e.name.clone(), value, e.unit.to_owned(), target, pass, by, vs, note]
}

/// A markdown table, padded so that it also reads as plain text.
pub(super) fn markdown_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let cols = header.len();
    let mut width: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (w, c) in width.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let line = |cells: Vec<String>| {
        let padded: Vec<String> = (0..cols)
            .map(|k| {
                let c = cells.get(k).cloned().unwrap_or_default();
                let pad = width[k] - c.chars().count();
                format!("{c}{}", " ".repeat(pad))
            })
            .collect();
        format!("| {} |\n", padded.join(" | "))
    };
    let mut out = line(header.iter().map(|s| (*s).to_owned()).collect());
    out += &line(width.iter().map(|&w| "-".repeat(w)).collect());
    for r in rows {
        out += &line(r.clone());
    }
    out
}

/// The main table: every entry but the per-phase shares.
pub(super) fn entries_table(entries: &[Entry]) -> String {
    let header = ["name", "value", "unit", "target", "pass", "by", "vs limit", "note"];
    let rows: Vec<Vec<String>> = entries.iter().filter(|e| !is_share(e)).map(row_cells).collect();
    markdown_table(&header, &rows)
}

/// Share entries are named `spark_share_<method>_<count>_<phase>`.
pub(super) fn is_share(e: &Entry) -> bool {
    e.name.starts_with("spark_share_")
}

/// The shares as one table: a row per phase, a column per (method, count).
pub(super) fn shares_table(entries: &[Entry], columns: &[(String, String)]) -> Option<String> {
    let shares: Vec<&Entry> = entries.iter().filter(|e| is_share(e)).collect();
    if shares.is_empty() {
        return None;
    }
    // The step's order: the fixed phases around every force seen, in first-seen order.
    let mut phases: Vec<String> =
        ["emission", "sort", "gather", "neighbours", "fused"].map(String::from).to_vec();
    for e in &shares {
        if let Some(Value::String(p)) = e.extra.get("phase")
            && p.starts_with("force_")
            && p != "force_other"
            && !phases.contains(p)
        {
            phases.push(p.clone());
        }
    }
    phases.extend(["force_other", "chaos", "integrate", "cull", "untimed"].map(String::from));
    let mut header = vec!["phase".to_owned()];
    header.extend(columns.iter().map(|(m, c)| format!("{m} {c}")));
    let rows: Vec<Vec<String>> = phases
        .iter()
        .map(|p| {
            let mut row = vec![p.clone()];
            for (m, c) in columns {
                let name = format!("spark_share_{m}_{c}_{p}");
                let cell = shares
                    .iter()
                    .find(|e| e.name == name)
                    .and_then(|e| e.value)
                    .map_or_else(String::new, |v| format!("{:.1}%", 100.0 * v));
                row.push(cell);
            }
            row
        })
        .collect();
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    Some(markdown_table(&header, &rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_judge_both_ways() {
        let t = Target::at_most(2.0);
        assert!(t.passes(1.5));
        assert!(!t.passes(6.0));
        assert_eq!(t.ratio(6.0), 3.0);
        let t = Target::at_least(30e6);
        assert!(t.passes(31e6));
        assert!(!t.passes(10e6));
        assert_eq!(t.ratio(10e6), 3.0);
    }

    #[test]
    fn json_entry_fields() {
        let e = Entry::new("fluid_step_ms_256", 3.0, "ms")
            .target(Target::at_most(2.0))
            .vs(Some(VsLimit::Sweeps(40.0)))
            .note("x")
            .extra("iterations", json!(7));
        let v = e.to_json();
        assert_eq!(v["name"], "fluid_step_ms_256");
        assert_eq!(v["value"], 3.0);
        assert_eq!(v["unit"], "ms");
        assert_eq!(v["target"], "<= 2");
        assert_eq!(v["pass"], false);
        assert_eq!(v["target_ratio"], 1.5);
        assert_eq!(v["equivalent_sweeps"], 40.0);
        assert_eq!(v["iterations"], 7);
        assert!(v.get("estimated").is_none());
        let est = Entry::new("projection_jacobi_ms_1024", 1e6, "ms").estimated().to_json();
        assert_eq!(est["estimated"], true);
        let unjudged = Entry::new("default_scene_s", 3.0, "s")
            .target(Target { judged: false, ..Target::at_most(15.0) })
            .to_json();
        assert_eq!(unjudged["pass"], Value::Null);
        assert!(unjudged.get("target_ratio").is_none());
    }

    #[test]
    fn values_format_with_three_digits_and_rate_prefixes() {
        assert_eq!(fmt_value(25_300_000.0, "spark-steps/s"), "25.3 M");
        assert_eq!(fmt_value(1.234e9, "cells/s"), "1.23 G");
        assert_eq!(fmt_value(0.5, "ms"), "0.500");
        assert_eq!(fmt_value(123.4, "ms"), "123");
        assert_eq!(fmt_value(12.34, "ms"), "12.3");
        assert_eq!(fmt_value(7.0, "iterations"), "7");
        assert_eq!(fmt_value(165_330.0, "iterations"), "165330");
    }

    #[test]
    fn json_list_keeps_name_value_unit_first_and_parses() {
        let entries = vec![
            Entry::new("b", 2.0, "ms").note("z").extra("iterations", json!(3)),
            Entry { value: None, ..Entry::new("a", 0.0, "") },
        ];
        let text = to_json(&entries);
        let first = text.lines().nth(2).unwrap().trim();
        assert_eq!(first, r#""name": "b","#);
        let v: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v.as_array().unwrap().len(), 2);
        assert_eq!(v[0]["iterations"], 3);
        assert_eq!(v[1]["value"], Value::Null);
        assert_eq!(to_json(&[]), "[\n]");
        assert!(serde_json::from_str::<Value>(&to_json(&[])).is_ok());
    }

    #[test]
    fn tables_pad_and_split_shares() {
        let entries = vec![
            Entry::new("a", 1.0, "ms"),
            Entry::new("spark_share_paper_1m_gather", 0.25, "fraction").extra("phase", json!("gather")),
        ];
        let t = entries_table(&entries);
        assert!(t.contains("| a "));
        assert!(!t.contains("spark_share"));
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines.iter().all(|l| l.chars().count() == lines[0].chars().count()));
        let s = shares_table(&entries, &[("paper".into(), "1m".into())]).unwrap();
        assert!(s.contains("gather"));
        assert!(s.contains("25.0%"));
    }
}
