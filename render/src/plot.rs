//! A line plot as SVG (the compression curve, score distributions).

use std::fmt::Write as _;

/// One line of a plot: (label, colour, points).
pub type Series<'a> = (&'a str, &'a str, Vec<(f64, f64)>);

/// An x–y line plot with axes, ticks and labels.
pub fn line_plot_svg(title: &str, x_label: &str, y_label: &str, series: &[Series]) -> String {
    let (w, h, ml, mr, mt, mb) = (640.0, 420.0, 80.0, 20.0, 40.0, 60.0);
    let pts = series.iter().flat_map(|s| s.2.iter().copied());
    let (mut x1, mut y1) = (0.0f64, 0.0f64);
    for (x, y) in pts {
        if x.is_finite() && y.is_finite() {
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
    }
    let x1 = if x1 > 0.0 { x1 * 1.05 } else { 1.0 };
    let y1 = if y1 > 0.0 { y1 * 1.05 } else { 1.0 };
    let sx = |x: f64| ml + (w - ml - mr) * x / x1;
    let sy = |y: f64| h - mb - (h - mt - mb) * y / y1;
    let mut s = frame((w, h, ml, mr, mt, mb), title, y_label, y1, &sy);
    for i in 0..=4 {
        let fx = x1 * i as f64 / 4.0;
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            sx(fx),
            h - mb + 16.0,
            num(fx)
        );
    }
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        (ml + w - mr) / 2.0,
        h - 18.0,
        esc(x_label)
    );
    for (k, (label, colour, p)) in series.iter().enumerate() {
        let d: Vec<String> = p
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| format!("{:.2},{:.2}", sx(x), sy(y)))
            .collect();
        if !d.is_empty() {
            let _ = write!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="2"/>"#,
                d.join(" ")
            );
        }
        let ly = mt + 16.0 * k as f64 + 8.0;
        let _ = write!(
            s,
            r#"<line x1="{}" y1="{ly}" x2="{}" y2="{ly}" stroke="{colour}" stroke-width="2"/>"#,
            ml + 12.0,
            ml + 36.0
        );
        let _ = write!(
            s,
            r#"<text x="{}" y="{}">{}</text>"#,
            ml + 42.0,
            ly + 4.0,
            esc(label)
        );
    }
    s.push_str("</svg>\n");
    s
}

/// The parts every plot shares: the SVG element, a white ground, the title, the axes, the
/// y ticks (0 to `y_top` in quarters, placed by `sy`) and the y label. Returns the open
/// SVG: the caller adds its marks and closes it.
fn frame(
    (w, h, ml, mr, mt, mb): (f64, f64, f64, f64, f64, f64),
    title: &str,
    y_label: &str,
    y_top: f64,
    sy: &dyn Fn(f64) -> f64,
) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="DejaVu Sans, sans-serif" font-size="12"><rect width="{w}" height="{h}" fill="white"/>"#
    );
    let _ = write!(
        s,
        r#"<text x="{}" y="24" font-size="15" text-anchor="middle">{}</text><path d="M{ml},{mt} L{ml},{} L{},{}" fill="none" stroke="black"/>"#,
        w / 2.0,
        esc(title),
        h - mb,
        w - mr,
        h - mb
    );
    for i in 0..=4 {
        let v = y_top * i as f64 / 4.0;
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"#,
            ml - 6.0,
            sy(v) + 4.0,
            num(v)
        );
    }
    let _ = write!(
        s,
        r#"<text x="18" y="{}" text-anchor="middle" transform="rotate(-90 18 {})">{}</text>"#,
        (mt + h - mb) / 2.0,
        (mt + h - mb) / 2.0,
        esc(y_label)
    );
    s
}

fn num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else if v.abs() >= 0.01 {
        format!("{v:.3}")
    } else {
        format!("{v:.2e}")
    }
}

fn esc(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// One bar: label, value, and an interval drawn as a whisker.
pub type Bar<'a> = (&'a str, f64, Option<(f64, f64)>);

/// A bar chart: labelled bars from zero, each with its interval as a whisker if given.
pub fn bar_chart_svg(title: &str, y_label: &str, bars: &[Bar], colour: &str) -> String {
    let (w, h, ml, mr, mt, mb) = (640.0, 380.0, 80.0, 20.0, 40.0, 90.0);
    let top = bars
        .iter()
        .flat_map(|b| [b.1, b.2.map_or(0.0, |i| i.1)])
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let top = if top > 0.0 { top * 1.1 } else { 1.0 };
    let sy = |y: f64| h - mb - (h - mt - mb) * (y / top).clamp(0.0, 1.0);
    let n = bars.len().max(1) as f64;
    let slot = (w - ml - mr) / n;
    let mut s = frame((w, h, ml, mr, mt, mb), title, y_label, top, &sy);
    for (k, (label, value, interval)) in bars.iter().enumerate() {
        let x = ml + slot * k as f64;
        let v = if value.is_finite() { *value } else { 0.0 };
        let _ = write!(
            s,
            r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{colour}"/>"#,
            x + 0.15 * slot,
            sy(v),
            0.7 * slot,
            (h - mb) - sy(v)
        );
        if let Some((lo, hi)) = interval {
            let cx = x + 0.5 * slot;
            let _ = write!(
                s,
                r#"<path d="M{cx:.1},{:.1} L{cx:.1},{:.1} M{:.1},{:.1} L{:.1},{:.1} M{:.1},{:.1} L{:.1},{:.1}" stroke="black" stroke-width="1.2"/>"#,
                sy(*lo),
                sy(*hi),
                cx - 6.0,
                sy(*lo),
                cx + 6.0,
                sy(*lo),
                cx - 6.0,
                sy(*hi),
                cx + 6.0,
                sy(*hi)
            );
        }
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end" transform="rotate(-35 {:.1} {:.1})">{}</text>"#,
            x + 0.5 * slot,
            h - mb + 14.0,
            x + 0.5 * slot,
            h - mb + 14.0,
            esc(label)
        );
    }
    s.push_str("</svg>");
    s
}

/// A histogram of the finite `values` in `bins` equal bins over their range.
pub fn histogram_svg(
    title: &str,
    x_label: &str,
    values: &[f64],
    bins: usize,
    colour: &str,
) -> String {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let bins = bins.max(1);
    let width = if hi > lo {
        (hi - lo) / bins as f64
    } else {
        1.0
    };
    let mut counts = vec![0usize; bins];
    for x in &v {
        let i = (((x - lo) / width) as usize).min(bins - 1);
        counts[i] += 1;
    }
    let labels: Vec<String> = (0..bins)
        .map(|i| {
            format!(
                "{}–{}",
                num(lo + width * i as f64),
                num(lo + width * (i + 1) as f64)
            )
        })
        .collect();
    let bars: Vec<Bar> = labels
        .iter()
        .zip(&counts)
        .map(|(l, &c)| (l.as_str(), c as f64, None))
        .collect();
    bar_chart_svg(
        &format!("{title} ({} runs)", v.len()),
        &format!("runs, by {x_label}"),
        &bars,
        colour,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_histogram_counts_every_value_once() {
        let svg = histogram_svg("t", "x", &[0.0, 0.1, 0.5, 0.9, 1.0, f64::NAN], 2, "#000");
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        assert!(svg.contains("(5 runs)"));
        // Two bins of the five finite values: 0, 0.1 (and 0.5, the edge) low; 0.9, 1 high.
        assert_eq!(svg.matches("<rect x=").count(), 2);
    }
}
