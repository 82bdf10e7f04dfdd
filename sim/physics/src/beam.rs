//! Closed forms of Euler–Bernoulli beam theory, the yardstick for the wall model.

/// Deflection under a point load `p_n` at distance `a_mm` from one end of a beam of span
/// `l_mm` clamped at both ends, at the load: P·a³·b³ / (3·E·I·L³).
pub fn clamped_clamped_deflection_at_load(p_n: f64, a_mm: f64, l_mm: f64, ei_n_mm2: f64) -> f64 {
    let b = l_mm - a_mm;
    p_n * a_mm.powi(3) * b.powi(3) / (3.0 * ei_n_mm2 * l_mm.powi(3))
}

/// Moment at the end nearer the load (distance `a_mm`), clamped-clamped: P·a·b²/L².
pub fn clamped_clamped_end_moment(p_n: f64, a_mm: f64, l_mm: f64) -> f64 {
    let b = l_mm - a_mm;
    p_n * a_mm * b * b / (l_mm * l_mm)
}

/// Tip deflection of a cantilever of length `l_mm` under a tip load: P·L³/(3·E·I).
pub fn cantilever_tip_deflection(p_n: f64, l_mm: f64, ei_n_mm2: f64) -> f64 {
    p_n * l_mm.powi(3) / (3.0 * ei_n_mm2)
}

/// Gibson & Ashby's in-plane Young's moduli of a hexagonal honeycomb whose inclined walls
/// (length `l`, thickness `t`) bend, with vertical walls of length `h` (the double walls,
/// along L) and cell angle `theta` (30° for regular hexagons), relative to the foil's.
/// Returns (E_W/E_s, E_L/E_s): across the ribbon and along it.
pub fn gibson_ashby_moduli(t_over_l: f64, h_over_l: f64, theta_rad: f64) -> (f64, f64) {
    let (s, c) = theta_rad.sin_cos();
    let k = t_over_l.powi(3);
    let across = k * c / ((h_over_l + s) * s * s);
    let along = k * (h_over_l + s) / (c * c * c);
    (across, along)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mid_span_reduces_to_pl3_over_192ei() {
        let d = clamped_clamped_deflection_at_load(1.0, 5.0, 10.0, 233.0);
        assert!((d - 1000.0 / (192.0 * 233.0)).abs() < 1e-12);
        let m = clamped_clamped_end_moment(1.0, 5.0, 10.0);
        assert!((m - 10.0 / 8.0).abs() < 1e-12);
    }

    #[test]
    fn regular_hexagons_are_isotropic() {
        let (w, l) = gibson_ashby_moduli(0.01, 1.0, 30f64.to_radians());
        assert!((w - l).abs() < 1e-15 && (w / 1e-6 - 2.3094).abs() < 1e-3);
    }
}
