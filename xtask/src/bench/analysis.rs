//! The pure parts of `cargo xtask bench`: reading criterion's estimates, fitting scaling
//! exponents, estimating Jacobi where it is too slow to run.

use anyhow::{Context, Result};
use serde_json::Value;

/// The median point estimate, in seconds, of one criterion `estimates.json`
/// (`{"median": {"point_estimate": <ns>, ...}, ...}`).
pub(super) fn median_seconds(estimates_json: &str) -> Result<f64> {
    let v: Value = serde_json::from_str(estimates_json).context("estimates.json is not JSON")?;
    let ns = v
        .get("median")
        .and_then(|m| m.get("point_estimate"))
        .and_then(Value::as_f64)
        .context("estimates.json has no median.point_estimate")?;
    anyhow::ensure!(ns.is_finite() && ns > 0.0, "estimates.json: median {ns} ns is not a positive time");
    Ok(ns * 1e-9)
}

/// The least-squares slope of `ln y` against `ln x`: the exponent `p` of `y ~ x^p`.
/// `None` with fewer than two distinct positive `x` or any non-positive value.
pub(super) fn fit_exponent(points: &[(f64, f64)]) -> Option<f64> {
    if points.len() < 2 || points.iter().any(|&(x, y)| !(x > 0.0 && y > 0.0)) {
        return None;
    }
    let n = points.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = points.iter().map(|&(x, y)| (x.ln(), y.ln())).unzip();
    let mx = lx.iter().sum::<f64>() / n;
    let my = ly.iter().sum::<f64>() / n;
    let sxx: f64 = lx.iter().map(|x| (x - mx) * (x - mx)).sum();
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    (sxx > 1e-12).then(|| sxy / sxx)
}

/// Median of the values (the mean of the middle two for an even count).
pub(super) fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let k = v.len() / 2;
    Some(if v.len() % 2 == 1 { v[k] } else { 0.5 * (v[k - 1] + v[k]) })
}

/// Jacobi's iterations at `n x n` from those measured at `n_ref x n_ref`: Jacobi needs
/// on the order of `n^2` sweeps to a fixed relative residual.
pub(super) fn scale_iterations(iters_ref: f64, n_ref: usize, n: usize) -> f64 {
    let r = n as f64 / n_ref as f64;
    iters_ref * r * r
}

/// Short label of a spark count in entry names: `10k`, `100k`, `1m`.
pub(super) fn count_label(n: usize) -> String {
    if n >= 1_000_000 && n.is_multiple_of(1_000_000) {
        format!("{}m", n / 1_000_000)
    } else if n >= 1000 && n.is_multiple_of(1000) {
        format!("{}k", n / 1000)
    } else {
        n.to_string()
    }
}

/// A force's name as it appears in entry names: `SparkVorticity` -> `spark_vorticity`;
/// anything but ASCII letters and digits becomes `_`.
pub(super) fn snake_case(name: &str) -> String {
    let mut out = String::new();
    let mut prev_lower = false;
    for c in name.chars() {
        if c.is_ascii_uppercase() {
            if prev_lower {
                out.push('_');
            }
            out.push(c.to_ascii_lowercase());
            prev_lower = false;
        } else if c.is_ascii_alphanumeric() {
            out.push(c);
            prev_lower = true;
        } else {
            if !out.is_empty() && !out.ends_with('_') {
                out.push('_');
            }
            prev_lower = false;
        }
    }
    out.trim_end_matches('_').to_owned()
}

/// A duration for people: `850 ms`, `12 s`, `3.2 min`, `5.1 h`, `4.0 days`.
pub(super) fn human_duration(seconds: f64) -> String {
    if seconds < 1.0 {
        format!("{:.0} ms", seconds * 1e3)
    } else if seconds < 120.0 {
        format!("{seconds:.0} s")
    } else if seconds < 7200.0 {
        format!("{:.1} min", seconds / 60.0)
    } else if seconds < 2.0 * 86400.0 {
        format!("{:.1} h", seconds / 3600.0)
    } else {
        format!("{:.1} days", seconds / 86400.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_is_read_in_seconds() {
        // The layout criterion 0.8 writes (trimmed to the fields that matter).
        let text = r#"{"mean":{"confidence_interval":{"confidence_level":0.95,"lower_bound":7.4e7,
            "upper_bound":9.7e7},"point_estimate":85751123.5,"standard_error":5873983.1},
            "median":{"confidence_interval":{"confidence_level":0.95,"lower_bound":6.6e7,
            "upper_bound":1.0e8},"point_estimate":75330353.0,"standard_error":1.07e7},
            "median_abs_dev":{"point_estimate":2.8e7},"slope":null,"std_dev":{"point_estimate":2.6e7}}"#;
        let s = median_seconds(text).unwrap();
        assert!((s - 0.075_330_353).abs() < 1e-12, "{s}");
    }

    #[test]
    fn bad_estimates_are_errors() {
        assert!(median_seconds("not json").is_err());
        assert!(median_seconds(r#"{"mean":{"point_estimate":1.0}}"#).is_err());
        assert!(median_seconds(r#"{"median":{"point_estimate":-3.0}}"#).is_err());
        assert!(median_seconds(r#"{"median":{"point_estimate":null}}"#).is_err());
    }

    #[test]
    fn exponent_of_exact_power_laws() {
        let cells = [128.0f64, 256.0, 512.0, 1024.0].map(|n| n * n);
        let linear: Vec<_> = cells.iter().map(|&c| (c, 3e-8 * c)).collect();
        assert!((fit_exponent(&linear).unwrap() - 1.0).abs() < 1e-9);
        let quadratic: Vec<_> = cells.iter().map(|&c| (c, 2.0 * c * c)).collect();
        assert!((fit_exponent(&quadratic).unwrap() - 2.0).abs() < 1e-9);
        let sub: Vec<_> = [1e4, 1e5, 1e6].iter().map(|&n: &f64| (n, 5.0 * n.powf(0.8))).collect();
        assert!((fit_exponent(&sub).unwrap() - 0.8).abs() < 1e-9);
    }

    #[test]
    fn exponent_is_a_least_squares_fit() {
        // ln y = [0, 1, 1, 3] at ln x = [0, 1, 2, 3]: the end points alone say 1.0, the
        // least-squares line through all four says 0.9.
        let pts: Vec<_> =
            [0.0f64, 1.0, 1.0, 3.0].iter().enumerate().map(|(k, &ly)| ((k as f64).exp(), ly.exp())).collect();
        assert!((fit_exponent(&pts).unwrap() - 0.9).abs() < 1e-9);
    }

    #[test]
    fn exponent_needs_two_distinct_positive_points() {
        assert_eq!(fit_exponent(&[]), None);
        assert_eq!(fit_exponent(&[(10.0, 1.0)]), None);
        assert_eq!(fit_exponent(&[(10.0, 1.0), (10.0, 2.0)]), None);
        assert_eq!(fit_exponent(&[(10.0, 1.0), (20.0, 0.0)]), None);
    }

    #[test]
    fn medians() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
    }

    #[test]
    fn jacobi_iterations_scale_with_the_square_of_the_size() {
        assert_eq!(scale_iterations(170_000.0, 128, 512), 170_000.0 * 16.0);
        assert_eq!(scale_iterations(700_000.0, 256, 1024), 700_000.0 * 16.0);
        assert_eq!(scale_iterations(10.0, 256, 256), 10.0);
    }

    #[test]
    fn force_names_in_snake_case() {
        assert_eq!(snake_case("Airflow"), "airflow");
        assert_eq!(snake_case("SparkVorticity"), "spark_vorticity");
        assert_eq!(snake_case("VaryingBuoyancy"), "varying_buoyancy");
        assert_eq!(snake_case("gust"), "gust");
        assert_eq!(snake_case("my force-2"), "my_force_2");
    }

    #[test]
    fn durations_for_people() {
        assert_eq!(human_duration(0.25), "250 ms");
        assert_eq!(human_duration(42.0), "42 s");
        assert_eq!(human_duration(600.0), "10.0 min");
        assert_eq!(human_duration(5.0 * 3600.0), "5.0 h");
        assert_eq!(human_duration(3.0 * 86400.0), "3.0 days");
    }

    #[test]
    fn count_labels() {
        assert_eq!(count_label(10_000), "10k");
        assert_eq!(count_label(100_000), "100k");
        assert_eq!(count_label(1_000_000), "1m");
        assert_eq!(count_label(2_500), "2500");
    }
}
