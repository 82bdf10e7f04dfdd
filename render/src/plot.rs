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
    let (x1, x_step) = nice_axis(x1);
    let (y1, y_step) = nice_axis(y1);
    let sx = |x: f64| ml + (w - ml - mr) * x / x1;
    let sy = |y: f64| h - mb - (h - mt - mb) * y / y1;
    let mut s = frame((w, h, ml, mr, mt, mb), title, y_label, (y1, y_step), &sy);
    for i in 0..=((x1 / x_step).round() as usize) {
        let fx = x_step * i as f64;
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
        // Each measured point marked where there are few (a sweep's values), so the line
        // is not read as measured between them.
        if d.len() <= 40 {
            for xy in &d {
                let (x, y) = xy.split_once(',').unwrap_or(("0", "0"));
                let _ = write!(s, r#"<circle cx="{x}" cy="{y}" r="3" fill="{colour}"/>"#);
            }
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

/// An axis from 0 that reaches `top` with a round tick step (1, 2, 2.5 or 5 × 10ⁿ, four to
/// eight ticks): the axis's end (a whole number of steps) and the step.
pub fn nice_axis(top: f64) -> (f64, f64) {
    if !(top.is_finite() && top > 0.0) {
        return (1.0, 0.25);
    }
    let raw = top / 4.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|&s| top / s <= 8.0 + 1e-9)
        .unwrap_or(10.0 * mag);
    ((top / step - 1e-9).ceil().max(1.0) * step, step)
}

/// The parts every plot shares: the SVG element, a white ground, the title, the axes, the
/// y ticks (0 to the axis's end at its round step, placed by `sy`) and the y label.
/// Returns the open SVG: the caller adds its marks and closes it.
fn frame(
    (w, h, ml, mr, mt, mb): (f64, f64, f64, f64, f64, f64),
    title: &str,
    y_label: &str,
    (y_top, y_step): (f64, f64),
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
    for i in 0..=((y_top / y_step).round() as usize) {
        let v = y_step * i as f64;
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

/// A tick's or a bin edge's number, without trailing zeros (2.5, 10, 0.02).
fn num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if (0.001..1e6).contains(&v.abs()) {
        let t = format!("{v:.3}");
        t.trim_end_matches('0').trim_end_matches('.').to_string()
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
    bar_chart(title, y_label, bars, colour, false)
}

/// [`bar_chart_svg`]; with `counts`, the y ticks are whole numbers (bars of runs).
fn bar_chart(title: &str, y_label: &str, bars: &[Bar], colour: &str, counts: bool) -> String {
    let (w, h, ml, mr, mt, mb) = (640.0, 380.0, 80.0, 20.0, 40.0, 90.0);
    let top = bars
        .iter()
        .flat_map(|b| [b.1, b.2.map_or(0.0, |i| i.1)])
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let (top, step) = match nice_axis(top) {
        (_, step) if counts && step < 1.0 => (top.ceil().max(1.0), 1.0),
        axis => axis,
    };
    let sy = |y: f64| h - mb - (h - mt - mb) * (y / top).clamp(0.0, 1.0);
    let n = bars.len().max(1) as f64;
    let slot = (w - ml - mr) / n;
    let mut s = frame((w, h, ml, mr, mt, mb), title, y_label, (top, step), &sy);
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
    // Bins on round edges: a round width that covers the range in at most `bins` bins,
    // from a multiple of it at or below the smallest value.
    let bins = bins.max(1);
    let width = if hi > lo {
        let (_, step) = nice_axis((hi - lo) / bins as f64 * 4.0);
        let mut w = step;
        while ((hi / w).floor() - (lo / w).floor()) as usize + 1 > bins {
            w *= 2.0;
        }
        w
    } else {
        1.0
    };
    let lo = if hi > lo {
        (lo / width).floor() * width
    } else {
        lo
    };
    let bins = if hi > lo {
        (((hi - lo) / width).floor() as usize + 1).min(bins)
    } else {
        1
    };
    let mut counts = vec![0usize; bins];
    for x in &v {
        let i = (((x - lo) / width) as usize).min(bins - 1);
        counts[i] += 1;
    }
    // As many decimals as the bin width needs (a bin 0.0005 wide: four).
    let places = (-width.log10().floor()).clamp(0.0, 9.0) as usize;
    let edge = |x: f64| {
        let t = format!("{x:.places$}");
        if t.contains('.') {
            t.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            t
        }
    };
    let labels: Vec<String> = (0..bins)
        .map(|i| {
            format!(
                "{}–{}",
                edge(lo + width * i as f64),
                edge(lo + width * (i + 1) as f64)
            )
        })
        .collect();
    bins_chart(title, x_label, &labels, &counts, colour)
}

/// A histogram of counts (problem points, cuts): one bin per whole number where the range
/// is short (at most `max_bins`), otherwise bins a whole, round number wide.
pub fn count_histogram_svg(
    title: &str,
    x_label: &str,
    values: &[usize],
    max_bins: usize,
    colour: &str,
) -> String {
    let lo = values.iter().copied().min().unwrap_or(0);
    let hi = values.iter().copied().max().unwrap_or(0);
    let mut width = 1usize;
    for w in [
        1, 2, 5, 10, 20, 25, 50, 100, 200, 250, 500, 1000, 2000, 5000,
    ] {
        width = w;
        if hi / w - lo / w < max_bins.max(1) {
            break;
        }
    }
    let first = lo / width;
    let bins = hi / width - first + 1;
    let mut counts = vec![0usize; bins];
    for &v in values {
        counts[v / width - first] += 1;
    }
    let labels: Vec<String> = (0..bins)
        .map(|i| {
            let a = (first + i) * width;
            if width == 1 {
                a.to_string()
            } else {
                format!("{a}–{}", a + width - 1)
            }
        })
        .collect();
    bins_chart(title, x_label, &labels, &counts, colour)
}

/// A histogram's bars: runs per labelled bin, whole-number ticks.
fn bins_chart(
    title: &str,
    x_label: &str,
    labels: &[String],
    counts: &[usize],
    colour: &str,
) -> String {
    let bars: Vec<Bar> = labels
        .iter()
        .zip(counts)
        .map(|(l, &c)| (l.as_str(), c as f64, None))
        .collect();
    bar_chart(
        &format!("{title} ({} runs)", counts.iter().sum::<usize>()),
        &format!("runs, by {x_label}"),
        &bars,
        colour,
        true,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_end_on_round_numbers_at_round_steps() {
        assert_eq!(nice_axis(90.2), (100.0, 20.0));
        assert_eq!(nice_axis(13.55), (14.0, 2.0));
        assert_eq!(nice_axis(1.0), (1.0, 0.2));
        assert_eq!(nice_axis(3.0), (3.0, 0.5));
        for top in [0.013, 0.77, 5.5, 67.65, 1234.0] {
            let (end, step) = nice_axis(top);
            let ticks = end / step;
            assert!(end >= top && (ticks - ticks.round()).abs() < 1e-9, "{top}");
            assert!(
                (4.0..=8.0 + 1e-9).contains(&ticks) || ticks < 4.0,
                "{top}: {ticks} ticks"
            );
            let mantissa = step / 10f64.powf(step.log10().floor());
            assert!(
                [1.0, 2.0, 2.5, 5.0]
                    .iter()
                    .any(|m| (m - mantissa).abs() < 1e-9),
                "{top}: step {step}"
            );
        }
        assert_eq!(num(2.5), "2.5");
        assert_eq!(num(20.0), "20");
    }

    #[test]
    fn counts_are_binned_by_whole_numbers() {
        let svg = count_histogram_svg("t", "x", &[0, 0, 1, 2, 2, 2], 30, "#000");
        // Zero, one and two each a bar of their own.
        assert_eq!(svg.matches("<rect x=").count(), 3, "{svg}");
        assert!(svg.contains(">0</text>") && svg.contains(">2</text>"));
        let wide = count_histogram_svg("t", "x", &[0, 95, 180], 30, "#000");
        assert!(wide.contains("0–9") && wide.contains("180–189"), "{wide}");
        // Runs are whole: no tick between 0 and 1.
        assert!(!svg.contains(">0.5<") && !svg.contains(">0.25<"), "{svg}");
        // Bins of a narrow range are labelled with the decimals they need.
        let narrow = histogram_svg("t", "mm", &[0.1991, 0.1995, 0.2], 10, "#000");
        assert!(narrow.contains("0.1991–"), "{narrow}");
    }

    #[test]
    fn a_histogram_counts_every_value_once() {
        let svg = histogram_svg("t", "x", &[0.0, 0.1, 0.5, 0.9, 1.0, f64::NAN], 2, "#000");
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        assert!(svg.contains("(5 runs)"));
        // Two bins a whole unit wide of the five finite values: 0 to 0.9, and 1.
        assert_eq!(svg.matches("<rect x=").count(), 2);
    }
}
