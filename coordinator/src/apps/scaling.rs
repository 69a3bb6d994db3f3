//! The map between the user's units and the `[0, 1]` search space.

use super::Problem;

/// Maps each variable affinely (in `log10` for log variables) onto `[0, 1]`.
#[derive(Debug, Clone)]
pub(crate) struct Scaling {
    axes: Vec<Axis>,
}

#[derive(Debug, Clone, Copy)]
struct Axis {
    lower: f64,
    upper: f64,
    log: bool,
    /// `t(lower)` where `t` is the identity or `log10`.
    origin: f64,
    /// `t(upper) − t(lower)`, positive by validation.
    span: f64,
}

impl Scaling {
    pub(crate) fn new(problem: &Problem) -> Self {
        let axes = problem
            .variables()
            .iter()
            .map(|v| {
                let t = |x: f64| if v.log { libm::log10(x) } else { x };
                Axis {
                    lower: v.lower,
                    upper: v.upper,
                    log: v.log,
                    origin: t(v.lower),
                    span: t(v.upper) - t(v.lower),
                }
            })
            .collect();
        Self { axes }
    }

    /// Scaled coordinates of a point in user units (clamped to `[0, 1]`).
    pub(crate) fn to_scaled(&self, x: &[f64]) -> Vec<f64> {
        self.axes
            .iter()
            .zip(x)
            .map(|(a, &x)| {
                let t = if a.log { libm::log10(x) } else { x };
                ((t - a.origin) / a.span).clamp(0.0, 1.0)
            })
            .collect()
    }

    /// User units of a scaled point; the ends map exactly onto the bounds, and round-off never
    /// leaves them.
    pub(crate) fn to_unscaled(&self, u: &[f64]) -> Vec<f64> {
        self.axes
            .iter()
            .zip(u)
            .map(|(a, &u)| {
                if u <= 0.0 {
                    return a.lower;
                }
                if u >= 1.0 {
                    return a.upper;
                }
                let t = a.origin + u * a.span;
                let x = if a.log { libm::pow(10.0, t) } else { t };
                x.clamp(a.lower, a.upper)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::apps::Variable;

    #[test]
    fn round_trips_and_hits_bounds_exactly() {
        let problem = Problem::new(vec![
            Variable::linear(-2.0, 6.0),
            Variable::log10(1e-6, 1.0),
        ])
        .expect("valid problem");
        let s = Scaling::new(&problem);
        assert_eq!(s.to_unscaled(&[0.0, 0.0]), vec![-2.0, 1e-6]);
        assert_eq!(s.to_unscaled(&[1.0, 1.0]), vec![6.0, 1.0]);
        let mid = s.to_unscaled(&[0.5, 0.5]);
        assert!(
            (mid[0] - 2.0).abs() < 1e-12 && (mid[1] / 1e-3 - 1.0).abs() < 1e-12,
            "{mid:?}"
        );
        let u = s.to_scaled(&[3.0, 1e-3]);
        let back = s.to_unscaled(&u);
        assert!(
            (back[0] - 3.0).abs() < 1e-12 && (back[1] / 1e-3 - 1.0).abs() < 1e-12,
            "{back:?}"
        );
    }
}
