//! A tangent basis's bookkeeping for the Lyapunov spectrum of a model:
//! the basis as n columns of n values, carried by whoever integrates it
//! (the reference, the CPU ensemble), re-orthonormalised by modified
//! Gram–Schmidt with each direction's log-growth over the window, and the
//! directions a sliding entry removed (−∞).

/// A direction whose norm falls below this many units in the last place of
/// its norm before re-orthonormalisation has collapsed (onto Σ's tangent
/// plane after a sliding entry).
const COLLAPSE_ULPS: f64 = 256.0;

/// The tangent basis's bookkeeping: each direction's log-growth over the
/// window, and which directions a sliding entry removed.
pub struct TangentBasis {
    n: usize,
    on: bool,
    logs: Vec<f64>,
    collapsed: Vec<bool>,
    window_started: bool,
}

impl TangentBasis {
    pub fn new(n: usize, on: bool) -> Self {
        Self {
            n,
            on,
            logs: vec![0.0; n],
            collapsed: vec![false; n],
            window_started: false,
        }
    }

    fn column(&self, x: &[f64], k: usize) -> Vec<f64> {
        x[k * self.n..(k + 1) * self.n].to_vec()
    }

    fn set_column(&self, x: &mut [f64], k: usize, c: &[f64]) {
        x[k * self.n..(k + 1) * self.n].copy_from_slice(c);
    }

    /// Every column times the matrix `s` (n², row by row).
    pub fn apply(&self, s: &[f64], x: &mut [f64]) {
        let n = self.n;
        for k in 0..n {
            let c = self.column(x, k);
            let out: Vec<f64> = (0..n)
                .map(|i| (0..n).map(|j| s[i * n + j] * c[j]).sum())
                .collect();
            self.set_column(x, k, &out);
        }
    }

    /// Modified Gram–Schmidt at time t. A direction that collapsed onto the
    /// others is set to zero and stays zero; at the window's start (t at or
    /// past `t_w0` for the first time) the growths restart, and zero
    /// directions are reseeded unless the state is sliding.
    pub fn reorthonormalise(&mut self, x: &mut [f64], t: f64, t_w0: f64, sliding: bool) {
        if !self.on {
            return;
        }
        let n = self.n;
        let starting = !self.window_started && t >= t_w0 * (1.0 - 1e-14);
        let in_window = self.window_started;
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(u, v)| u * v).sum::<f64>();
        let mut done: Vec<Vec<f64>> = Vec::with_capacity(n);
        for k in 0..n {
            let mut c = self.column(x, k);
            let before = dot(&c, &c).sqrt();
            for q in &done {
                let d = dot(q, &c);
                c.iter_mut().zip(q).for_each(|(ci, qi)| *ci -= d * qi);
            }
            let norm = dot(&c, &c).sqrt();
            let collapsed = before == 0.0 || norm <= COLLAPSE_ULPS * f64::EPSILON * before;
            if collapsed {
                c = vec![0.0; n];
                if in_window || (starting && sliding) {
                    self.collapsed[k] = true;
                }
            } else {
                c.iter_mut().for_each(|v| *v /= norm);
                if in_window {
                    self.logs[k] += norm.ln();
                }
                done.push(c.clone());
            }
            self.set_column(x, k, &c);
        }
        if starting {
            self.window_started = true;
            self.logs.iter_mut().for_each(|l| *l = 0.0);
            if !sliding {
                self.reseed(x, &mut done);
            }
        }
    }

    /// Fills zero columns with unit vectors orthogonal to the others.
    fn reseed(&self, x: &mut [f64], done: &mut Vec<Vec<f64>>) {
        let n = self.n;
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(u, v)| u * v).sum::<f64>();
        for k in 0..n {
            if self.column(x, k).iter().any(|&v| v != 0.0) {
                continue;
            }
            for e in 0..n {
                let mut c = vec![0.0; n];
                c[e] = 1.0;
                for q in done.iter() {
                    let d = dot(q, &c);
                    c.iter_mut().zip(q).for_each(|(ci, qi)| *ci -= d * qi);
                }
                let norm = dot(&c, &c).sqrt();
                if norm > 1e-3 {
                    c.iter_mut().for_each(|v| *v /= norm);
                    self.set_column(x, k, &c);
                    done.push(c);
                    break;
                }
            }
        }
    }

    /// The exponents over a window of `window` time units, largest first.
    pub fn exponents(&self, window: f64) -> Vec<f64> {
        exponents_of(&self.logs, &self.collapsed, window)
    }
}

/// The exponents of directions whose log-growths over a window of
/// `window` time units are `logs`, largest first; −∞ for a direction that
/// `collapsed` (a basis kept elsewhere, as by the wgpu kernel, included).
pub fn exponents_of(logs: &[f64], collapsed: &[bool], window: f64) -> Vec<f64> {
    let mut l: Vec<f64> = logs
        .iter()
        .zip(collapsed)
        .map(|(log, &c)| if c { f64::NEG_INFINITY } else { log / window })
        .collect();
    l.sort_by(|a, b| b.total_cmp(a));
    l
}

impl TangentBasis {}
