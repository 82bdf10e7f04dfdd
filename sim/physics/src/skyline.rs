//! A symmetric positive-definite solver in skyline (variable band) storage, and the
//! reverse Cuthill–McKee ordering that keeps a lattice's skyline low.
//!
//! Each row is stored from its first non-zero column to the diagonal; a Cholesky factor
//! has the same profile, so no fill falls outside it. For the frame of a few hundred
//! points around a cut this is a few hundred thousand entries and a millisecond.

/// Lower triangle of an SPD matrix, rows from `first[i]` to `i`.
#[derive(Clone, Debug)]
pub struct Skyline {
    first: Vec<usize>,
    start: Vec<usize>,
    data: Vec<f64>,
}

/// The factorisation met a pivot that is not positive: the matrix is singular (a part
/// that nothing holds) or not positive definite.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error(
    "equation {equation}: pivot {pivot:e} is not positive (nothing holds this degree of freedom)"
)]
pub struct NotPositive {
    pub equation: usize,
    pub pivot: f64,
}

impl Skyline {
    /// A zero matrix whose row `i` may hold columns `first[i]..=i`.
    pub fn new(first: Vec<usize>) -> Skyline {
        let mut start = Vec::with_capacity(first.len() + 1);
        let mut n = 0;
        for (i, &f) in first.iter().enumerate() {
            start.push(n);
            n += i + 1 - f.min(i);
        }
        start.push(n);
        let first = first.iter().enumerate().map(|(i, &f)| f.min(i)).collect();
        Skyline {
            first,
            start,
            data: vec![0.0; n],
        }
    }

    pub fn len(&self) -> usize {
        self.first.len()
    }

    pub fn is_empty(&self) -> bool {
        self.first.is_empty()
    }

    fn idx(&self, i: usize, j: usize) -> Option<usize> {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        (j >= self.first[i]).then(|| self.start[i] + j - self.first[i])
    }

    /// Adds `v` at (i, j) (and its mirror). Entries outside the profile are a caller bug
    /// and are dropped.
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        if let Some(k) = self.idx(i, j) {
            self.data[k] += v;
        }
    }

    /// Cholesky factorisation in place (A = L·Lᵀ).
    pub fn factor(&mut self) -> Result<(), NotPositive> {
        let n = self.len();
        for i in 0..n {
            let fi = self.first[i];
            let si = self.start[i];
            for j in fi..=i {
                let fj = self.first[j];
                let sj = self.start[j];
                let k0 = fi.max(fj);
                let mut sum = self.data[si + j - fi];
                let ri = &self.data[si + k0 - fi..si + j - fi];
                let rj = &self.data[sj + k0 - fj..sj + j - fj];
                sum -= ri.iter().zip(rj).map(|(a, b)| a * b).sum::<f64>();
                if j < i {
                    let d = self.data[sj + j - fj];
                    self.data[si + j - fi] = sum / d;
                } else {
                    if sum.is_nan() || sum <= 0.0 || sum.is_infinite() {
                        return Err(NotPositive {
                            equation: i,
                            pivot: sum,
                        });
                    }
                    self.data[si + i - fi] = sum.sqrt();
                }
            }
        }
        Ok(())
    }

    /// Solves A·x = b in place with the factor.
    pub fn solve(&self, b: &mut [f64]) {
        let n = self.len();
        for i in 0..n {
            let fi = self.first[i];
            let si = self.start[i];
            let row = &self.data[si..si + i - fi];
            let s: f64 = row.iter().zip(&b[fi..i]).map(|(l, y)| l * y).sum();
            b[i] = (b[i] - s) / self.data[si + i - fi];
        }
        for i in (0..n).rev() {
            let fi = self.first[i];
            let si = self.start[i];
            b[i] /= self.data[si + i - fi];
            let x = b[i];
            for (k, l) in (fi..i).zip(&self.data[si..si + i - fi]) {
                b[k] -= l * x;
            }
        }
    }
}

/// Reverse Cuthill–McKee order of a graph's vertices (every component), starting each
/// component from a pseudo-peripheral vertex. Returns `order[k]` = the vertex placed k-th.
pub fn reverse_cuthill_mckee(adjacency: &[Vec<usize>]) -> Vec<usize> {
    let n = adjacency.len();
    let mut placed = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let bfs_far = |start: usize, placed: &[bool]| -> usize {
        let mut seen = vec![false; n];
        let mut queue = std::collections::VecDeque::from([start]);
        seen[start] = true;
        let mut last = start;
        while let Some(x) = queue.pop_front() {
            last = x;
            for &y in &adjacency[x] {
                if !seen[y] && !placed[y] {
                    seen[y] = true;
                    queue.push_back(y);
                }
            }
        }
        last
    };
    for root in 0..n {
        if placed[root] {
            continue;
        }
        let far = bfs_far(bfs_far(root, &placed), &placed);
        let begin = order.len();
        placed[far] = true;
        order.push(far);
        let mut k = begin;
        while k < order.len() {
            let x = order[k];
            k += 1;
            let mut next: Vec<usize> = adjacency[x]
                .iter()
                .copied()
                .filter(|&y| !placed[y])
                .collect();
            next.sort_by_key(|&y| (adjacency[y].len(), y));
            next.dedup();
            for y in next {
                if !placed[y] {
                    placed[y] = true;
                    order.push(y);
                }
            }
        }
    }
    order.reverse();
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn solves_a_banded_spd_system_as_the_dense_one() {
        // A tridiagonal-plus matrix with a known solution.
        let n = 7;
        let first: Vec<usize> = (0..n).map(|i: usize| i.saturating_sub(2)).collect();
        let mut a = Skyline::new(first);
        let mut dense = vec![vec![0.0; n]; n];
        for i in 0..n {
            for j in i.saturating_sub(2)..=i {
                let v = if i == j {
                    6.0 + i as f64
                } else {
                    -1.0 - 0.1 * j as f64
                };
                a.add(i, j, v);
                dense[i][j] = v;
                dense[j][i] = v;
            }
        }
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut b: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| dense[i][j] * x[j]).sum())
            .collect();
        a.factor().expect("SPD");
        a.solve(&mut b);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-12, "{i}: {} vs {}", b[i], x[i]);
        }
    }

    #[test]
    fn a_singular_matrix_is_refused() {
        let mut a = Skyline::new(vec![0, 0]);
        a.add(0, 0, 1.0);
        a.add(1, 0, 1.0);
        a.add(1, 1, 1.0);
        assert_eq!(a.factor().map_err(|e| e.equation), Err(1));
    }

    #[test]
    fn rcm_orders_a_path_end_to_end() {
        // A path graph given in scrambled labels: RCM puts neighbours next to each other.
        let path = [3, 0, 4, 1, 2];
        let mut adj = vec![Vec::new(); 5];
        for w in path.windows(2) {
            adj[w[0]].push(w[1]);
            adj[w[1]].push(w[0]);
        }
        let order = reverse_cuthill_mckee(&adj);
        let pos: Vec<usize> = (0..5)
            .map(|v| order.iter().position(|&x| x == v).expect("placed"))
            .collect();
        for w in path.windows(2) {
            assert_eq!(pos[w[0]].abs_diff(pos[w[1]]), 1);
        }
    }
}
