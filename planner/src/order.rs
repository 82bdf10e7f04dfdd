//! Cutting order: nearest neighbour from the start, then 2-opt, minimising the time of
//! travel and rotation between cuts (the axes move together, so a move costs the longer
//! of the two). Knife angles are folded modulo 180°, each to the fold nearest the previous.

use scenes::geom::Vec2;

/// Smallest rotation between two knife directions, modulo 180°, in degrees.
pub fn fold_delta_deg(a: f64, b: f64) -> f64 {
    let d = (b - a).rem_euclid(180.0);
    d.min(180.0 - d)
}

/// Time of one move in minutes.
fn cost(p: (Vec2, f64), q: (Vec2, f64), xy_rate: f64, a_rate: f64) -> f64 {
    (p.0.dist(q.0) / xy_rate).max(fold_delta_deg(p.1, q.1) / a_rate)
}

/// An order of `cuts` (point, knife degrees) starting from `start`.
pub fn order(cuts: &[(Vec2, f64)], start: (Vec2, f64), xy_rate: f64, a_rate: f64) -> Vec<usize> {
    let n = cuts.len();
    if n == 0 {
        return Vec::new();
    }
    let mut used = vec![false; n];
    let mut route = Vec::with_capacity(n);
    let mut at = start;
    for _ in 0..n {
        let mut best = (f64::INFINITY, usize::MAX);
        for (i, &c) in cuts.iter().enumerate() {
            if !used[i] {
                let k = cost(at, c, xy_rate, a_rate);
                if k < best.0 || (k == best.0 && i < best.1) {
                    best = (k, i);
                }
            }
        }
        used[best.1] = true;
        route.push(best.1);
        at = cuts[best.1];
    }
    // 2-opt on the open path (start fixed).
    let node = |k: usize, route: &[usize]| if k == 0 { start } else { cuts[route[k - 1]] };
    let mut improved = true;
    let mut passes = 0;
    while improved && passes < 20 {
        improved = false;
        passes += 1;
        for i in 1..n {
            for j in i + 1..=n {
                // Reverse route[i-1..j-1]: edges (i-1 → i) and (j → j+1) in path positions.
                let a = node(i - 1, &route);
                let b = node(i, &route);
                let c = node(j, &route);
                let before = cost(a, b, xy_rate, a_rate)
                    + if j < n {
                        cost(c, node(j + 1, &route), xy_rate, a_rate)
                    } else {
                        0.0
                    };
                let after = cost(a, c, xy_rate, a_rate)
                    + if j < n {
                        cost(b, node(j + 1, &route), xy_rate, a_rate)
                    } else {
                        0.0
                    };
                if after + 1e-12 < before {
                    route[i - 1..j].reverse();
                    improved = true;
                }
            }
        }
    }
    route
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folding_and_a_line_of_points() {
        assert_eq!(fold_delta_deg(10.0, 190.0), 0.0);
        assert_eq!(fold_delta_deg(170.0, 10.0), 20.0);
        let pts: Vec<(Vec2, f64)> = [5.0, 1.0, 3.0, 2.0, 4.0]
            .iter()
            .map(|x| (Vec2::new(*x, 0.0), 0.0))
            .collect();
        let r = order(&pts, (Vec2::ZERO, 0.0), 1000.0, 1000.0);
        let xs: Vec<f64> = r.iter().map(|&i| pts[i].0.x).collect();
        assert_eq!(xs, vec![1.0, 2.0, 3.0, 4.0, 5.0]);
    }
}
