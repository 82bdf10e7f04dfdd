//! A linear plane frame: Euler–Bernoulli beam elements (cubic Hermite bending, linear
//! axial), three degrees of freedom a point (ux, uy, θ), optionally on an elastic
//! (Winkler) foundation along the elements.
//!
//! Without a foundation the element is exact for loads at its points, so one element per
//! straight piece of wall gives the beam-theory answer; a foundation makes the element an
//! approximation whose error falls with its length (the consistent foundation matrix),
//! so walls are then split (see the tests).

use super::skyline::{reverse_cuthill_mckee, NotPositive, Skyline};
use scenes::geom::Vec2;

/// One beam element between two points.
#[derive(Clone, Debug, PartialEq)]
pub struct Element {
    pub a: usize,
    pub b: usize,
    /// Axial stiffness E·A, N.
    pub ea_n: f64,
    /// Bending stiffness E·I, N·mm².
    pub ei_n_mm2: f64,
    /// Foundation stiffness per length of element, both in-plane directions, N/mm².
    pub foundation_n_per_mm2: f64,
}

/// Points, elements and which degrees of freedom are held (ux, uy, θ).
#[derive(Clone, Debug, Default)]
pub struct Frame {
    pub points: Vec<Vec2>,
    pub elements: Vec<Element>,
    pub held: Vec<[bool; 3]>,
    /// Degrees of freedom shared between two points (a periodic boundary).
    pub ties: Vec<Tie>,
}

/// Point `from` moves with point `to` in the degrees of freedom marked (ux, uy, θ): one
/// equation for both (held where `to`'s is held). A point tied to one that is itself tied
/// is not allowed.
#[derive(Clone, Debug, PartialEq)]
pub struct Tie {
    pub from: usize,
    pub to: usize,
    pub dofs: [bool; 3],
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    #[error("element {element}: {message}")]
    BadElement { element: usize, message: String },
    #[error("tie {tie}: needs two distinct points of the frame, neither tied to a third")]
    BadTie { tie: usize },
    #[error("point {point} is not held by anything (a free part): {source}")]
    Unheld {
        point: usize,
        #[source]
        source: NotPositive,
    },
}

/// Element stiffness in the frame's axes, dofs (ux, uy, θ) at a then b.
pub fn element_stiffness(p1: Vec2, p2: Vec2, e: &Element) -> [[f64; 6]; 6] {
    let d = p2 - p1;
    let l = d.norm();
    let (c, s) = (d.x / l, d.y / l);
    let local = local_stiffness(l, e);
    // T maps frame dofs to element axes (axial, transverse, θ).
    let t = rotation6(c, s);
    let mut out = [[0.0; 6]; 6];
    // out = Tᵀ · local · T
    let mut lt = [[0.0; 6]; 6];
    for i in 0..6 {
        for j in 0..6 {
            lt[i][j] = (0..6).map(|k| local[i][k] * t[k][j]).sum();
        }
    }
    for i in 0..6 {
        for j in 0..6 {
            out[i][j] = (0..6).map(|k| t[k][i] * lt[k][j]).sum();
        }
    }
    out
}

fn rotation6(c: f64, s: f64) -> [[f64; 6]; 6] {
    let mut t = [[0.0; 6]; 6];
    for o in [0, 3] {
        t[o][o] = c;
        t[o][o + 1] = s;
        t[o + 1][o] = -s;
        t[o + 1][o + 1] = c;
        t[o + 2][o + 2] = 1.0;
    }
    t
}

/// Element stiffness in its own axes (axial u, transverse v, θ) at each end.
fn local_stiffness(l: f64, e: &Element) -> [[f64; 6]; 6] {
    let mut k = [[0.0; 6]; 6];
    let a = e.ea_n / l;
    k[0][0] = a;
    k[0][3] = -a;
    k[3][0] = -a;
    k[3][3] = a;
    let b = e.ei_n_mm2 / (l * l * l);
    let bend = [
        [12.0, 6.0 * l, -12.0, 6.0 * l],
        [6.0 * l, 4.0 * l * l, -6.0 * l, 2.0 * l * l],
        [-12.0, -6.0 * l, 12.0, -6.0 * l],
        [6.0 * l, 2.0 * l * l, -6.0 * l, 4.0 * l * l],
    ];
    let kf = e.foundation_n_per_mm2;
    let f = kf * l / 420.0;
    let found = [
        [156.0, 22.0 * l, 54.0, -13.0 * l],
        [22.0 * l, 4.0 * l * l, 13.0 * l, -3.0 * l * l],
        [54.0, 13.0 * l, 156.0, -22.0 * l],
        [-13.0 * l, -3.0 * l * l, -22.0 * l, 4.0 * l * l],
    ];
    let idx = [1, 2, 4, 5];
    for i in 0..4 {
        for j in 0..4 {
            k[idx[i]][idx[j]] += b * bend[i][j] + f * found[i][j];
        }
    }
    // The foundation along the element's axis (linear shape functions).
    let g = kf * l / 6.0;
    k[0][0] += 2.0 * g;
    k[3][3] += 2.0 * g;
    k[0][3] += g;
    k[3][0] += g;
    k
}

/// End forces of an element in its own axes (axial, shear, moment at a; then at b), the
/// forces the element's ends exert on it, N and N·mm.
pub fn end_forces(frame: &Frame, element: usize, u: &[f64]) -> [f64; 6] {
    let e = &frame.elements[element];
    let (p1, p2) = (frame.points[e.a], frame.points[e.b]);
    let d = p2 - p1;
    let l = d.norm();
    let t = rotation6(d.x / l, d.y / l);
    let mut ue = [0.0; 6];
    for k in 0..3 {
        ue[k] = u[3 * e.a + k];
        ue[3 + k] = u[3 * e.b + k];
    }
    let mut ul = [0.0; 6];
    for i in 0..6 {
        ul[i] = (0..6).map(|j| t[i][j] * ue[j]).sum();
    }
    let k = local_stiffness(l, e);
    let mut f = [0.0; 6];
    for i in 0..6 {
        f[i] = (0..6).map(|j| k[i][j] * ul[j]).sum();
    }
    f
}

/// A factorised frame: solves for displacements under loads at its points.
#[derive(Clone, Debug)]
pub struct Factored {
    /// Equation of each dof (3 per point), `None` where held.
    eq: Vec<Option<usize>>,
    matrix: Skyline,
}

impl Frame {
    /// Adds a point and returns its index.
    pub fn point(&mut self, p: Vec2) -> usize {
        self.points.push(p);
        self.held.push([false; 3]);
        self.points.len() - 1
    }

    /// Validates the elements, orders the equations (reverse Cuthill–McKee over the
    /// points), assembles and factorises. `regularisation_n_per_mm` is added to every
    /// free translation and (per mm²) rotation: a part that nothing holds then moves
    /// freely instead of failing the factorisation; 0 makes such a part an error.
    pub fn factor(&self, regularisation_n_per_mm: f64) -> Result<Factored, FrameError> {
        let n = self.points.len();
        let mut adj = vec![Vec::new(); n];
        for (i, e) in self.elements.iter().enumerate() {
            let bad = |m: &str| FrameError::BadElement {
                element: i,
                message: m.into(),
            };
            if e.a >= n || e.b >= n || e.a == e.b {
                return Err(bad("needs two distinct points of the frame"));
            }
            let l = self.points[e.a].dist(self.points[e.b]);
            if l.is_nan() || l <= 1e-9 || l.is_infinite() {
                return Err(bad("has no length"));
            }
            if !(e.ea_n > 0.0 && e.ei_n_mm2 > 0.0 && e.foundation_n_per_mm2 >= 0.0) {
                return Err(bad("stiffness must be positive"));
            }
            adj[e.a].push(e.b);
            adj[e.b].push(e.a);
        }
        let mut tied = vec![[None; 3]; n];
        for (i, t) in self.ties.iter().enumerate() {
            let chained = self.ties.iter().any(|u| u.from == t.to);
            if t.from >= n || t.to >= n || t.from == t.to || chained {
                return Err(FrameError::BadTie { tie: i });
            }
            for (slot, &on) in tied[t.from].iter_mut().zip(&t.dofs) {
                if on {
                    *slot = Some(t.to);
                }
            }
            adj[t.from].push(t.to);
            adj[t.to].push(t.from);
        }
        let order = reverse_cuthill_mckee(&adj);
        let mut eq = vec![None; 3 * n];
        let mut next = 0;
        for &p in &order {
            for d in 0..3 {
                if !self.held[p][d] && tied[p][d].is_none() {
                    eq[3 * p + d] = Some(next);
                    next += 1;
                }
            }
        }
        for p in 0..n {
            for d in 0..3 {
                if let Some(to) = tied[p][d] {
                    eq[3 * p + d] = eq[3 * to + d];
                }
            }
        }
        // Profile: the lowest equation each equation couples to.
        let mut first: Vec<usize> = (0..next).collect();
        for e in &self.elements {
            let eqs: Vec<usize> = (0..3)
                .filter_map(|d| eq[3 * e.a + d])
                .chain((0..3).filter_map(|d| eq[3 * e.b + d]))
                .collect();
            if let Some(&lo) = eqs.iter().min() {
                for &q in &eqs {
                    first[q] = first[q].min(lo);
                }
            }
        }
        let mut m = Skyline::new(first);
        for e in &self.elements {
            let k = element_stiffness(self.points[e.a], self.points[e.b], e);
            let dofs = [
                3 * e.a,
                3 * e.a + 1,
                3 * e.a + 2,
                3 * e.b,
                3 * e.b + 1,
                3 * e.b + 2,
            ];
            for i in 0..6 {
                let Some(qi) = eq[dofs[i]] else { continue };
                for j in 0..=i {
                    let Some(qj) = eq[dofs[j]] else { continue };
                    m.add(qi, qj, k[i][j]);
                }
            }
        }
        if regularisation_n_per_mm > 0.0 {
            // Once an equation (a tied one stands for two dofs).
            let mut seen = vec![false; next];
            for &q in eq.iter().flatten() {
                if !std::mem::replace(&mut seen[q], true) {
                    m.add(q, q, regularisation_n_per_mm);
                }
            }
        }
        m.factor().map_err(|source| {
            let dof = eq
                .iter()
                .position(|q| *q == Some(source.equation))
                .unwrap_or(0);
            FrameError::Unheld {
                point: dof / 3,
                source,
            }
        })?;
        Ok(Factored { eq, matrix: m })
    }
}

impl Factored {
    /// Displacements (ux, uy, θ per point; 0 where held) under `loads` (fx, fy, moment per
    /// point; loads on held dofs are taken by the supports).
    pub fn solve(&self, loads: &[f64]) -> Vec<f64> {
        let mut b = vec![0.0; self.matrix.len()];
        for (dof, q) in self.eq.iter().enumerate() {
            if let (Some(q), Some(f)) = (q, loads.get(dof)) {
                b[*q] += *f;
            }
        }
        self.matrix.solve(&mut b);
        self.eq.iter().map(|q| q.map_or(0.0, |q| b[q])).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn beam(n: usize, l: f64, ei: f64, kf: f64) -> Frame {
        let mut f = Frame::default();
        for i in 0..=n {
            f.point(Vec2::new(l * i as f64 / n as f64, 0.0));
        }
        for i in 0..n {
            f.elements.push(Element {
                a: i,
                b: i + 1,
                ea_n: 1e6,
                ei_n_mm2: ei,
                foundation_n_per_mm2: kf,
            });
        }
        f
    }

    #[test]
    fn a_clamped_beam_under_a_point_load_is_exact_with_two_elements() {
        // Clamped–clamped, load P at a from one end: w = P a³ b³ / (3 E I L³).
        let (l, ei, p) = (10.0, 233.3, 1.0);
        for a in [5.0, 1.0] {
            let mut f = Frame::default();
            let pts = [0.0, a, l];
            for x in pts {
                f.point(Vec2::new(x, 0.0));
            }
            for i in 0..2 {
                f.elements.push(Element {
                    a: i,
                    b: i + 1,
                    ea_n: 1e6,
                    ei_n_mm2: ei,
                    foundation_n_per_mm2: 0.0,
                });
            }
            f.held[0] = [true; 3];
            f.held[2] = [true; 3];
            let fac = f.factor(0.0).expect("held");
            let mut loads = vec![0.0; 9];
            loads[4] = -p;
            let u = fac.solve(&loads);
            let b = l - a;
            let exact = p * a.powi(3) * b.powi(3) / (3.0 * ei * l.powi(3));
            assert!(
                (-u[4] - exact).abs() < 1e-9 * exact,
                "a = {a}: {} vs {exact}",
                -u[4]
            );
        }
    }

    #[test]
    fn a_long_beam_on_the_foundation_matches_hetenyi() {
        // Infinite beam on a Winkler foundation, point load P: w0 = P β / (2 k), with
        // β = (k / 4EI)^¼. A beam of 8 decay lengths each side is long enough (e^-8).
        let (ei, k, p): (f64, f64, f64) = (233.3, 2.0, 1.0);
        let beta = (k / (4.0 * ei)).powf(0.25);
        let exact = p * beta / (2.0 * k);
        let half = 8.0 / beta;
        let mut errors = Vec::new();
        for n in [8, 16, 64] {
            let mut f = beam(2 * n, 2.0 * half, ei, k);
            // Free ends: the foundation holds it.
            f.held[0] = [false; 3];
            let fac = f.factor(0.0).expect("the foundation holds it");
            let mut loads = vec![0.0; 3 * (2 * n + 1)];
            loads[3 * n + 1] = p;
            let u = fac.solve(&loads);
            errors.push((u[3 * n + 1] - exact).abs() / exact);
        }
        assert!(errors[2] < 0.002, "{errors:?}");
        assert!(errors[0] > errors[1] && errors[1] > errors[2], "{errors:?}");
    }

    #[test]
    fn the_foundation_holds_a_turned_beam_across_and_along_it() {
        // The same beam at 30°, loaded across (Hetényi) and along (a bar on an elastic
        // foundation: u0 = P / (2 √(EA k))).
        let (ei, ea, k, p): (f64, f64, f64, f64) = (233.3, 5e4, 2.0, 1.0);
        let beta = (k / (4.0 * ei)).powf(0.25);
        let across = p * beta / (2.0 * k);
        let along = p / (2.0 * (ea * k).sqrt());
        let n = 400;
        let half = 8.0 / beta.min((k / ea).sqrt());
        let dir = Vec2::from_angle(30f64.to_radians());
        let mut f = Frame::default();
        for i in 0..=2 * n {
            f.point(dir * (half * (i as f64 / n as f64 - 1.0)));
        }
        for i in 0..2 * n {
            f.elements.push(Element {
                a: i,
                b: i + 1,
                ea_n: ea,
                ei_n_mm2: ei,
                foundation_n_per_mm2: k,
            });
        }
        let fac = f.factor(0.0).expect("the foundation holds it");
        for (load, exact) in [(dir.perp(), across), (dir, along)] {
            let mut loads = vec![0.0; 3 * (2 * n + 1)];
            loads[3 * n] = p * load.x;
            loads[3 * n + 1] = p * load.y;
            let u = fac.solve(&loads);
            let got = Vec2::new(u[3 * n], u[3 * n + 1]).dot(load);
            assert!((got - exact).abs() < 0.005 * exact, "{got} vs {exact}");
        }
    }

    #[test]
    fn a_tie_makes_two_cantilevers_one_and_a_chain_of_ties_is_refused() {
        // Two cantilevers of span l side by side, their tips tied in deflection and
        // rotation: a load P on one tip shares out evenly, w = P l³ / (2 · 3 E I); the
        // tips' axial motion stays their own.
        let (l, ei, p) = (10.0, 233.3, 1.0);
        let mut f = Frame::default();
        for y in [0.0, 20.0] {
            let root = f.point(Vec2::new(0.0, y));
            let tip = f.point(Vec2::new(l, y));
            f.held[root] = [true; 3];
            f.elements.push(Element {
                a: root,
                b: tip,
                ea_n: 1e6,
                ei_n_mm2: ei,
                foundation_n_per_mm2: 0.0,
            });
        }
        f.ties.push(Tie {
            from: 3,
            to: 1,
            dofs: [false, true, true],
        });
        let fac = f.factor(0.0).expect("factor");
        let mut loads = vec![0.0; 12];
        loads[3 * 3 + 1] = p;
        loads[3 * 3] = p;
        let u = fac.solve(&loads);
        let exact = p * l.powi(3) / (6.0 * ei);
        assert!(
            (u[3 + 1] - exact).abs() < 1e-9 * exact,
            "{} vs {exact}",
            u[4]
        );
        assert!((u[3 + 1] - u[3 * 3 + 1]).abs() < 1e-12);
        assert!(
            u[3].abs() < 1e-12,
            "the untied axial motion of the other tip"
        );
        assert!(u[3 * 3] > 0.0);
        f.ties.push(Tie {
            from: 1,
            to: 2,
            dofs: [true; 3],
        });
        assert!(matches!(f.factor(0.0), Err(FrameError::BadTie { tie: 0 })));
    }

    #[test]
    fn a_part_nothing_holds_is_named() {
        let f = beam(2, 4.0, 1.0, 0.0);
        assert!(matches!(f.factor(0.0), Err(FrameError::Unheld { .. })));
        assert!(f.factor(1e-6).is_ok());
    }
}
