//! `fireflake wedge collect DIR`: the runs of a wedge gathered into `wedge.csv`,
//! `wedge.md`, `wedge.json`, `contact.png` (the last frame of every run, labelled) and
//! `plots/METRIC-vs-AXIS.png` for each numeric axis.

use std::fmt::Write as _;
use std::path::Path;

use image::RgbImage;
use serde::Serialize;

use crate::compare::metric_rows;
use crate::error::{CliError, CliResult};
use crate::figure::{load_png, save_png};
use crate::font;
use crate::output::write_atomic;
use crate::plot;
use crate::run::frame_png;
use crate::session::slug;

use super::{PLAN_FILE, PlanJson, read_run_json, run_dir, status_of};

/// Most runs the contact sheet shows (the first ones); the tables hold every run.
pub const CONTACT_MAX: usize = 400;

/// One run's row.
#[derive(Debug, Clone, Serialize)]
struct Row {
    index: usize,
    values: Vec<String>,
    seed: u64,
    status: &'static str,
    frames_done: u64,
    frames_requested: u64,
    wall_s: Option<f64>,
    metrics: Vec<Option<f64>>,
}

#[derive(Debug, Serialize)]
struct WedgeJson<'a> {
    tool: &'static str,
    version: &'static str,
    spec: &'a str,
    axes: &'a [String],
    metrics: Vec<&'static str>,
    runs: Vec<RunJson<'a>>,
}

#[derive(Debug, Serialize)]
struct RunJson<'a> {
    index: usize,
    folder: String,
    values: std::collections::BTreeMap<&'a str, &'a str>,
    seed: u64,
    status: &'static str,
    frames_done: u64,
    frames_requested: u64,
    wall_s: Option<f64>,
    metrics: std::collections::BTreeMap<&'static str, Option<f64>>,
}

/// What a collection found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Collected {
    /// Runs in the plan.
    pub runs: usize,
    /// Runs finished.
    pub done: usize,
}

/// Reads the plan of the wedge in `dir`: exit 4 when there is none.
fn read_plan(dir: &Path) -> CliResult<PlanJson> {
    let path = dir.join(PLAN_FILE);
    let bytes = std::fs::read(&path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            CliError::io(format!(
                "`{}` holds no wedge (no {PLAN_FILE}); give the --out folder of `fireflake wedge`",
                dir.display()
            ))
        } else {
            CliError::io_at("cannot read", &path, &e)
        }
    })?;
    serde_json::from_slice(&bytes)
        .map_err(|e| CliError::io(format!("`{}` does not read: {e}", path.display())))
}

/// A CSV field: quoted when it holds a comma, quote or line break.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_owned() }
}

fn number_text(v: Option<f64>) -> String {
    v.map_or_else(String::new, |x| format!("{x}"))
}

/// Gathers the wedge in `dir` (see the module's documentation).
pub fn collect(dir: &Path, quiet: bool) -> CliResult<Collected> {
    let plan = read_plan(dir)?;
    let metrics: Vec<(&'static str, &'static str)> = metric_rows().collect();
    let rows: Vec<Row> = plan
        .runs
        .iter()
        .map(|p| {
            let json = read_run_json(&run_dir(dir, p.index));
            let j = json.as_ref();
            let get = |ptr: &str| j.and_then(|j| j.pointer(ptr));
            Row {
                index: p.index,
                values: p.values.clone(),
                seed: p.seed,
                status: status_of(j).word(),
                frames_done: get("/frames_done").and_then(serde_json::Value::as_u64).unwrap_or(0),
                frames_requested: get("/frames_requested").and_then(serde_json::Value::as_u64).unwrap_or(0),
                wall_s: get("/timings/wall").and_then(serde_json::Value::as_f64),
                metrics: metrics
                    .iter()
                    .map(|(m, _)| get(&format!("/metrics/{m}")).and_then(serde_json::Value::as_f64))
                    .collect(),
            }
        })
        .collect();
    let done = rows.iter().filter(|r| r.status == "done").count();

    // wedge.csv
    let mut csv = String::from("index");
    for a in &plan.axes {
        write!(csv, ",{}", csv_field(a)).ok();
    }
    csv.push_str(",seed,status,frames_done,wall_s");
    for (m, _) in &metrics {
        write!(csv, ",{m}").ok();
    }
    csv.push('\n');
    for r in &rows {
        write!(csv, "{}", r.index).ok();
        for v in &r.values {
            write!(csv, ",{}", csv_field(v)).ok();
        }
        write!(csv, ",{},{},{},{}", r.seed, r.status, r.frames_done, number_text(r.wall_s)).ok();
        for m in &r.metrics {
            write!(csv, ",{}", number_text(*m)).ok();
        }
        csv.push('\n');
    }
    write_atomic(&dir.join("wedge.csv"), csv.as_bytes())?;

    // wedge.md
    let mut md = format!(
        "# Wedge `{}`\n\n{} runs: {done} done, {} not.\n\n| run |",
        plan.spec,
        rows.len(),
        rows.len() - done
    );
    for a in &plan.axes {
        write!(md, " `{a}` |").ok();
    }
    md.push_str(" seed | status | frames | wall s |");
    for (m, _) in &metrics {
        write!(md, " {m} |").ok();
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(plan.axes.len() + 4 + metrics.len()));
    md.push('\n');
    for r in &rows {
        write!(md, "| {:04} |", r.index).ok();
        for v in &r.values {
            write!(md, " {} |", v.replace('|', "\\|")).ok();
        }
        write!(
            md,
            " {} | {} | {}/{} | {} |",
            r.seed,
            r.status,
            r.frames_done,
            r.frames_requested,
            r.wall_s.map_or_else(String::new, |w| format!("{w:.1}"))
        )
        .ok();
        for m in &r.metrics {
            write!(md, " {} |", m.map_or_else(String::new, |x| format!("{x:.4}"))).ok();
        }
        md.push('\n');
    }
    md.push_str("\nThe metrics (each run's `run.json`, `metrics`):\n\n");
    for (m, what) in &metrics {
        writeln!(md, "- `{m}`: {what}").ok();
    }
    write_atomic(&dir.join("wedge.md"), md.as_bytes())?;

    // wedge.json
    let json = WedgeJson {
        tool: "fireflake",
        version: crate::session::VERSION,
        spec: &plan.spec,
        axes: &plan.axes,
        metrics: metrics.iter().map(|m| m.0).collect(),
        runs: rows
            .iter()
            .map(|r| RunJson {
                index: r.index,
                folder: format!("runs/{:04}", r.index),
                values: plan
                    .axes
                    .iter()
                    .map(String::as_str)
                    .zip(r.values.iter().map(String::as_str))
                    .collect(),
                seed: r.seed,
                status: r.status,
                frames_done: r.frames_done,
                frames_requested: r.frames_requested,
                wall_s: r.wall_s,
                metrics: metrics.iter().map(|m| m.0).zip(r.metrics.iter().copied()).collect(),
            })
            .collect(),
    };
    let text = serde_json::to_string_pretty(&json)
        .map_err(|e| CliError::io(format!("cannot format wedge.json: {e}")))?;
    write_atomic(&dir.join("wedge.json"), text.as_bytes())?;

    // contact.png
    let contact = contact_sheet(dir, &plan, &rows);
    if let Some(img) = contact {
        save_png(&dir.join("contact.png"), &img)?;
    }

    // plots/METRIC-vs-AXIS.png
    let mut plots = 0;
    for (k, axis) in plan.axes.iter().enumerate() {
        let numbers: Vec<Option<f64>> = plan.runs.iter().map(|p| p.numbers[k]).collect();
        let mut distinct: Vec<f64> = numbers.iter().flatten().copied().collect();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        if !plan.numeric[k] || distinct.len() < 2 {
            continue;
        }
        for (m, (name, _)) in metrics.iter().enumerate() {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .zip(&numbers)
                .filter(|(r, _)| r.status == "done")
                .filter_map(|(r, x)| Some(((*x)?, r.metrics[m]?)))
                .collect();
            let title = format!("{name} against {axis}, {} runs (line: the mean at each value)", pts.len());
            let img = plot::scatter(&title, axis, name, &pts);
            save_png(&dir.join("plots").join(format!("{name}-vs-{}.png", slug(axis))), &img)?;
            plots += 1;
        }
    }
    if !quiet {
        eprintln!(
            "fireflake: collected {} runs ({done} done) -> {}/wedge.{{csv,md,json}}{}{}",
            rows.len(),
            dir.display(),
            if contact_exists(dir) { ", contact.png" } else { "" },
            if plots > 0 { format!(", {plots} plots in plots/") } else { String::new() }
        );
    }
    Ok(Collected { runs: rows.len(), done })
}

fn contact_exists(dir: &Path) -> bool {
    dir.join("contact.png").is_file()
}

/// The last frame of each run (the first [`CONTACT_MAX`]), in a grid, each labelled with
/// its index, values and seed; `None` when no run drew frames.
fn contact_sheet(dir: &Path, plan: &PlanJson, rows: &[Row]) -> Option<RgbImage> {
    let shown = &rows[..rows.len().min(CONTACT_MAX)];
    let frames: Vec<Option<RgbImage>> = shown
        .iter()
        .map(|r| {
            (r.frames_done > 0)
                .then(|| load_png(&run_dir(dir, r.index).join(frame_png(r.frames_done as usize))).ok())
                .flatten()
        })
        .collect();
    let first = frames.iter().flatten().next()?;
    let cols = (shown.len() as f64).sqrt().ceil().max(1.0) as u32;
    let rows_n = (shown.len() as u32).div_ceil(cols);
    let tw = first.width().clamp(64, 200);
    let th = ((u64::from(first.height()) * u64::from(tw) / u64::from(first.width().max(1))) as u32).max(1);
    let label_h = 2 * (font::HEIGHT + 2) + 2;
    let gap = 4;
    let (cw, ch) = (tw + gap, th + label_h + gap);
    let mut sheet = RgbImage::from_pixel(cols * cw + gap, rows_n * ch + gap, image::Rgb([10, 10, 12]));
    let short: Vec<&str> = plan.axes.iter().map(|a| a.rsplit('.').next().unwrap_or(a)).collect();
    for (k, (r, f)) in shown.iter().zip(&frames).enumerate() {
        let (cx, cy) = (gap + (k as u32 % cols) * cw, gap + (k as u32 / cols) * ch);
        match f {
            Some(img) => {
                let t = image::imageops::resize(img, tw, th, image::imageops::FilterType::Triangle);
                image::imageops::replace(&mut sheet, &t, i64::from(cx), i64::from(cy));
            }
            None => {
                for y in cy..cy + th {
                    for x in cx..cx + tw {
                        sheet.put_pixel(x, y, image::Rgb([40, 20, 20]));
                    }
                }
                font::draw_text(
                    &mut sheet,
                    i64::from(cx + 4),
                    i64::from(cy + 4),
                    r.status,
                    1,
                    [230, 120, 110],
                );
            }
        }
        let mut line1 = format!("{:04}", r.index);
        if plan.seeds || plan.axes.is_empty() {
            write!(line1, " seed {}", r.seed).ok();
        }
        let line2: Vec<String> = short.iter().zip(&r.values).map(|(a, v)| format!("{a}={v}")).collect();
        let fit = |s: String| {
            let max = (tw / font::ADVANCE) as usize;
            if s.chars().count() > max { s.chars().take(max).collect() } else { s }
        };
        let ty = cy + th + 2;
        font::draw_text(&mut sheet, i64::from(cx), i64::from(ty), &fit(line1), 1, [230, 230, 235]);
        font::draw_text(
            &mut sheet,
            i64::from(cx),
            i64::from(ty + font::HEIGHT + 2),
            &fit(line2.join(" ")),
            1,
            [200, 200, 205],
        );
    }
    Some(sheet)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_are_quoted_when_needed() {
        assert_eq!(csv_field("0.5"), "0.5");
        assert_eq!(csv_field("[1, 2]"), "\"[1, 2]\"");
        assert_eq!(csv_field("a\"b"), "\"a\"\"b\"");
    }
}
