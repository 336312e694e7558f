//! Plots: the trace plot (a spark's path over the flame, with labelled position axes) and
//! the scatter plots of a wedge's metrics against its axes.

use ff_grid::{Real, Vector};
use image::RgbImage;

use crate::font;
use crate::render::flame_color;
use crate::trace::Trace;

/// Blends `color` into pixel `(x, y)` with opacity `a`.
fn blend(img: &mut RgbImage, x: i64, y: i64, color: [f32; 3], a: f32) {
    if x < 0 || y < 0 || x >= i64::from(img.width()) || y >= i64::from(img.height()) || a <= 0.0 {
        return;
    }
    let p = img.get_pixel_mut(x as u32, y as u32);
    for (ch, c) in p.0.iter_mut().zip(color) {
        let v = f32::from(*ch) / 255.0 * (1.0 - a) + c * a;
        *ch = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    }
}

/// An anti-aliased segment of `width` pixels.
pub fn line(img: &mut RgbImage, a: Vector, b: Vector, width: f32, color: [f32; 3], alpha: f32) {
    let r = 0.5 * width;
    let ab = b - a;
    let len2 = ab.length_squared().max(1e-12);
    let (x0, x1) = ((a.x.min(b.x) - r - 1.0).floor() as i64, (a.x.max(b.x) + r + 1.0).ceil() as i64);
    let (y0, y1) = ((a.y.min(b.y) - r - 1.0).floor() as i64, (a.y.max(b.y) + r + 1.0).ceil() as i64);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let p = Vector::new(x as f32 + 0.5, y as f32 + 0.5);
            let t = ((p - a).dot(ab) / len2).clamp(0.0, 1.0);
            let d = (p - (a + ab * t)).length();
            blend(img, x, y, color, alpha * (r + 0.5 - d).clamp(0.0, 1.0));
        }
    }
}

/// An anti-aliased filled disc.
pub fn disc(img: &mut RgbImage, c: Vector, r: f32, color: [f32; 3], alpha: f32) {
    line(img, c, c, 2.0 * r, color, alpha);
}

/// The path of `t` over the flame at its release, `zoom` pixels per grid cell, framed
/// by axes in domain units with ticks every 0.2.
#[must_use]
pub fn trace_plot(t: &Trace, zoom: u32) -> RgbImage {
    let shape = *t.temperature.shape();
    let zoom = zoom.max(1);
    let (pw, ph) = (shape.nx() as u32 * zoom, shape.ny() as u32 * zoom);
    let ts = (pw / 256).clamp(1, 3);
    let (left, right, top, bottom) = (26 * ts + 12, 14 * ts + 6, 12 * ts + 10, 20 * ts + 12);
    let mut img = RgbImage::from_pixel(pw + left + right, ph + top + bottom, image::Rgb([18, 18, 22]));
    let to_unit = shape.h() / zoom as f32;
    let inv_tmax = if t.t_max > 0.0 { 1.0 / t.t_max } else { 0.0 };
    for y in 0..ph {
        for x in 0..pw {
            let p = Vector::new((x as f32 + 0.5) * to_unit, (ph as f32 - y as f32 - 0.5) * to_unit);
            let c = flame_color(t.temperature.sample(p) * inv_tmax);
            let px = img.get_pixel_mut(x + left, y + top);
            for (ch, c) in px.0.iter_mut().zip(c) {
                *ch = ((0.75 * c + 0.02).clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
    }
    let px_per_unit = pw as f32 / (shape.nx() as f32 * shape.h());
    let to_px =
        |x: Real, y: Real| Vector::new(left as f32 + x * px_per_unit, (top + ph) as f32 - y * px_per_unit);
    let extent = shape.extent();
    let grey = [0.55, 0.55, 0.6];
    let ticks = |max: Real| (0..).map(|k| k as Real * 0.2).take_while(move |v| *v <= max + 1e-4);
    for v in ticks(extent.x) {
        let a = to_px(v, 0.0);
        line(&mut img, a, to_px(v, extent.y), 1.0, grey, 0.18);
        line(&mut img, a, a + Vector::new(0.0, 4.0 * ts as f32), 1.0, grey, 1.0);
        let label = format!("{v:.1}");
        let w = font::text_width(&label, ts) as f32;
        font::draw_text(
            &mut img,
            (a.x - 0.5 * w) as i64,
            (a.y + 6.0 * ts as f32) as i64,
            &label,
            ts,
            [200, 200, 205],
        );
    }
    for v in ticks(extent.y) {
        let a = to_px(0.0, v);
        line(&mut img, a, to_px(extent.x, v), 1.0, grey, 0.18);
        line(&mut img, a, a - Vector::new(4.0 * ts as f32, 0.0), 1.0, grey, 1.0);
        let label = format!("{v:.1}");
        let w = font::text_width(&label, ts) as f32;
        font::draw_text(
            &mut img,
            (a.x - w - 7.0 * ts as f32) as i64,
            (a.y - 3.5 * ts as f32) as i64,
            &label,
            ts,
            [200, 200, 205],
        );
    }
    let (c0, c1) = (to_px(0.0, 0.0), to_px(extent.x, extent.y));
    for (a, b) in [(c0, Vector::new(c1.x, c0.y)), (c0, Vector::new(c0.x, c1.y))] {
        line(&mut img, a, b, 1.0, grey, 1.0);
    }
    let xl = (c0.x + 0.5 * (c1.x - c0.x)) as i64;
    font::draw_text(&mut img, xl, (c0.y + 16.0 * ts as f32) as i64, "x", ts, [220, 220, 225]);
    font::draw_text(&mut img, 3, (c1.y + 0.5 * (c0.y - c1.y)) as i64, "y", ts, [220, 220, 225]);
    let title = format!("{}: {} steps, {} sideways reversals", t.method, t.points.len() - 1, t.reversals);
    font::draw_text(
        &mut img,
        i64::from(left),
        i64::from(top / 2) - i64::from(3 * ts),
        &title,
        ts,
        [235, 235, 240],
    );
    // The path: a dark casing, then the line, brightening from cyan to white with time.
    let pts: Vec<Vector> = t.points.iter().map(|p| to_px(p.x, p.y)).collect();
    let n = pts.len().max(2) as f32;
    let w = 1.2 * zoom as f32;
    for pair in pts.windows(2) {
        line(&mut img, pair[0], pair[1], w + 2.0, [0.0, 0.0, 0.0], 0.5);
    }
    for (k, pair) in pts.windows(2).enumerate() {
        let s = k as f32 / n;
        let color = [0.35 + 0.65 * s, 0.85 + 0.15 * s, 1.0];
        line(&mut img, pair[0], pair[1], w, color, 1.0);
    }
    for (k, p) in pts.iter().enumerate().skip(1) {
        if k % 5 == 0 {
            disc(&mut img, *p, 0.9 * zoom as f32, [1.0, 1.0, 1.0], 0.9);
        }
    }
    if let Some(&p0) = pts.first() {
        disc(&mut img, p0, 2.6 * zoom as f32, [0.0, 0.0, 0.0], 0.6);
        disc(&mut img, p0, 2.0 * zoom as f32, [0.3, 1.0, 0.45], 1.0);
    }
    img
}

/// Numbers as axis labels print them: short, without trailing zeros.
#[must_use]
pub fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    let s = if !(1e-3..1e5).contains(&a) {
        format!("{v:.2e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    };
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s
    }
}

/// A scatter plot of `points` (x, y) with a line through the mean y at each x: the
/// title on top, labelled axes with five ticks each. Non-finite points are left out.
#[must_use]
pub fn scatter(title: &str, x_label: &str, y_label: &str, points: &[(f64, f64)]) -> RgbImage {
    let (w, h) = (560u32, 360u32);
    let (left, right, top, bottom) = (64u32, 20u32, 28u32, 44u32);
    let mut img = RgbImage::from_pixel(w, h, image::Rgb([18, 18, 22]));
    let pts: Vec<(f64, f64)> =
        points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
    let span = |vals: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        if !lo.is_finite() {
            (0.0, 1.0)
        } else if hi - lo < 1e-12 * lo.abs().max(1.0) {
            (lo - 0.5 * lo.abs().max(1e-3), hi + 0.5 * hi.abs().max(1e-3))
        } else {
            let pad = 0.05 * (hi - lo);
            (lo - pad, hi + pad)
        }
    };
    let (x0, x1) = span(&mut pts.iter().map(|p| p.0));
    let (y0, y1) = span(&mut pts.iter().map(|p| p.1));
    let (pw, ph) = (f64::from(w - left - right), f64::from(h - top - bottom));
    let to_px = |x: f64, y: f64| {
        Vector::new(
            (f64::from(left) + (x - x0) / (x1 - x0) * pw) as f32,
            (f64::from(top) + ph - (y - y0) / (y1 - y0) * ph) as f32,
        )
    };
    let grey = [0.55, 0.55, 0.6];
    let text = [200, 200, 205];
    for k in 0..5 {
        let f = f64::from(k) / 4.0;
        let (xv, yv) = (x0 + f * (x1 - x0), y0 + f * (y1 - y0));
        let a = to_px(xv, y0);
        line(&mut img, a, to_px(xv, y1), 1.0, grey, 0.15);
        line(&mut img, a, a + Vector::new(0.0, 4.0), 1.0, grey, 1.0);
        let label = tick_label(xv);
        let lw = font::text_width(&label, 1) as f32;
        font::draw_text(&mut img, (a.x - 0.5 * lw) as i64, (a.y + 7.0) as i64, &label, 1, text);
        let b = to_px(x0, yv);
        line(&mut img, b, to_px(x1, yv), 1.0, grey, 0.15);
        line(&mut img, b, b - Vector::new(4.0, 0.0), 1.0, grey, 1.0);
        let label = tick_label(yv);
        let lw = font::text_width(&label, 1) as f32;
        font::draw_text(&mut img, (b.x - lw - 7.0) as i64, (b.y - 4.0) as i64, &label, 1, text);
    }
    let (c0, c1) = (to_px(x0, y0), to_px(x1, y1));
    line(&mut img, c0, Vector::new(c1.x, c0.y), 1.0, grey, 1.0);
    line(&mut img, c0, Vector::new(c0.x, c1.y), 1.0, grey, 1.0);
    let xw = font::text_width(x_label, 1) as f32;
    font::draw_text(
        &mut img,
        (c0.x + 0.5 * (c1.x - c0.x) - 0.5 * xw) as i64,
        i64::from(h) - 16,
        x_label,
        1,
        text,
    );
    font::draw_text(&mut img, 4, 14, y_label, 1, text);
    font::draw_text(&mut img, i64::from(left), 4, title, 1, [235, 235, 240]);
    // The mean at each x, in x order.
    let mut xs: Vec<f64> = pts.iter().map(|p| p.0).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let means: Vec<Vector> = xs
        .iter()
        .map(|&x| {
            let ys: Vec<f64> = pts.iter().filter(|p| p.0 == x).map(|p| p.1).collect();
            to_px(x, ys.iter().sum::<f64>() / ys.len() as f64)
        })
        .collect();
    for pair in means.windows(2) {
        line(&mut img, pair[0], pair[1], 1.5, [1.0, 0.6, 0.2], 0.9);
    }
    for &(x, y) in &pts {
        disc(&mut img, to_px(x, y), 3.0, [0.35, 0.85, 1.0], 0.9);
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(2.0), "2");
        assert_eq!(tick_label(150.0), "150");
        assert_eq!(tick_label(0.0), "0");
        assert_eq!(tick_label(1.5e-5), "1.50e-5");
    }

    #[test]
    fn scatter_draws_its_points() {
        let img = scatter("t", "x", "y", &[(0.0, 0.0), (1.0, 1.0), (1.0, 0.5), (f64::NAN, 2.0)]);
        assert_eq!(img.dimensions(), (560, 360));
        // A point's colour is there (cyan-ish), and the lone constant plot still draws.
        assert!(img.pixels().any(|p| p.0[2] > 200 && p.0[0] < 150));
        let flat = scatter("t", "x", "y", &[(1.0, 3.0)]);
        assert!(flat.pixels().any(|p| p.0[2] > 200 && p.0[0] < 150));
    }
}
