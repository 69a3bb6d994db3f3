//! Evaluated points, so the search never pays twice for the same point.

use std::collections::HashMap;

use super::EvalOutcome;

/// Whether two scaled points are within `tolerance` of each other in every coordinate.
pub(crate) fn same_point(a: &[f64], b: &[f64], tolerance: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tolerance)
}

/// Evaluated points in scaled coordinates with their (normalised) outcomes.
///
/// Points are hashed by the grid cell (of width `4 · tolerance`) of every coordinate, so a
/// lookup inspects one bucket instead of the whole history; pattern-search points sit on a
/// lattice and share coordinates, which defeats ordering by one coordinate. A coordinate within
/// the tolerance of a cell edge also looks in the neighbouring cell, and the grid is offset by
/// an irrational fraction of a cell so lattice coordinates (`0.5`, `0.75`, ...) are not on edges.
#[derive(Debug, Clone)]
pub(crate) struct Cache {
    tolerance: f64,
    /// Cell width; zero for exact matching.
    cell: f64,
    buckets: HashMap<Vec<i64>, Vec<usize>>,
    entries: Vec<(Vec<f64>, EvalOutcome)>,
}

/// Fraction of a cell the grid is shifted by (`1/π`).
const GRID_OFFSET: f64 = std::f64::consts::FRAC_1_PI;

/// A lookup with more coordinates near cell edges than this scans every entry instead of
/// `2^k` buckets.
const MAX_AMBIGUOUS: usize = 8;

impl Cache {
    pub(crate) fn new(tolerance: f64) -> Self {
        Self {
            tolerance,
            cell: 4.0 * tolerance,
            buckets: HashMap::new(),
            entries: Vec::new(),
        }
    }

    /// The outcome of a point within the tolerance of `point`, if one was evaluated.
    pub(crate) fn get(&self, point: &[f64]) -> Option<&EvalOutcome> {
        self.find(point).map(|i| &self.entries[i].1)
    }

    /// Records an outcome; a point already present keeps its first outcome.
    pub(crate) fn insert(&mut self, point: Vec<f64>, outcome: EvalOutcome) {
        if self.find(&point).is_some() {
            return;
        }
        let key: Vec<i64> = point.iter().map(|&u| self.cell_of(u).0).collect();
        self.buckets
            .entry(key)
            .or_default()
            .push(self.entries.len());
        self.entries.push((point, outcome));
    }

    fn find(&self, point: &[f64]) -> Option<usize> {
        let cells: Vec<(i64, Option<i64>)> = point.iter().map(|&u| self.cell_of(u)).collect();
        let ambiguous: Vec<usize> = (0..cells.len()).filter(|&i| cells[i].1.is_some()).collect();
        let matches = |i: &usize| same_point(&self.entries[*i].0, point, self.tolerance);
        if ambiguous.len() > MAX_AMBIGUOUS {
            return (0..self.entries.len()).find(matches);
        }
        let mut key: Vec<i64> = cells.iter().map(|c| c.0).collect();
        for mask in 0..1usize << ambiguous.len() {
            for (bit, &dim) in ambiguous.iter().enumerate() {
                key[dim] = match (mask >> bit & 1, cells[dim]) {
                    (1, (_, Some(neighbour))) => neighbour,
                    (_, (own, _)) => own,
                };
            }
            if let Some(found) = self
                .buckets
                .get(&key)
                .and_then(|b| b.iter().copied().find(matches))
            {
                return Some(found);
            }
        }
        None
    }

    /// The cell of a coordinate, and the neighbouring cell if the coordinate is within the
    /// tolerance of the edge between them.
    fn cell_of(&self, u: f64) -> (i64, Option<i64>) {
        if self.cell == 0.0 {
            // Exact matching: the bits are the cell (`+ 0.0` folds −0 into +0).
            return ((u + 0.0).to_bits() as i64, None);
        }
        let t = u / self.cell + GRID_OFFSET;
        let base = t.floor();
        let frac = (t - base) * self.cell;
        // Coordinates live in [0, 1], so the cell index fits an i64 for any tolerance that
        // leaves a non-zero cell.
        let own = base as i64;
        let neighbour = if frac <= self.tolerance {
            Some(own - 1)
        } else if self.cell - frac <= self.tolerance {
            Some(own + 1)
        } else {
            None
        };
        (own, neighbour)
    }

    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.entries.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_points_within_tolerance_only() {
        let mut cache = Cache::new(1e-6);
        for i in 0..50 {
            let x = f64::from(i) / 50.0;
            cache.insert(vec![x, 1.0 - x], EvalOutcome::Value(x));
        }
        assert_eq!(cache.len(), 50);
        assert_eq!(
            cache.get(&[0.2 + 5e-7, 0.8 - 5e-7]),
            Some(&EvalOutcome::Value(0.2))
        );
        assert_eq!(
            cache.get(&[0.2, 0.8 + 2e-6]),
            None,
            "second coordinate differs"
        );
        assert_eq!(cache.get(&[0.21, 0.79]), None);
        cache.insert(vec![0.2, 0.8], EvalOutcome::Value(99.0));
        assert_eq!(cache.len(), 50, "a duplicate is not stored twice");
        assert_eq!(cache.get(&[0.2, 0.8]), Some(&EvalOutcome::Value(0.2)));
    }

    #[test]
    fn matches_across_cell_edges_and_exactly_with_zero_tolerance() {
        let tolerance = 1e-3;
        let mut cache = Cache::new(tolerance);
        // Walk a point across several cell edges; every nearby query must find it.
        for i in 0..200 {
            let u = 0.3 + f64::from(i) * 1.3e-4;
            let mut local = Cache::new(tolerance);
            local.insert(vec![u, 0.5], EvalOutcome::Value(1.0));
            for q in [u - 0.9e-3, u - 1e-4, u, u + 1e-4, u + 0.9e-3] {
                assert!(local.get(&[q, 0.5]).is_some(), "u = {u}, q = {q}");
            }
            assert!(local.get(&[u + 1.1e-3, 0.5]).is_none(), "u = {u}");
            cache.insert(vec![u, 0.5], EvalOutcome::Value(1.0));
        }
        let mut exact = Cache::new(0.0);
        exact.insert(vec![0.25, 0.0], EvalOutcome::Value(3.0));
        assert!(exact.get(&[0.25, -0.0]).is_some());
        assert!(exact.get(&[0.25 + f64::EPSILON, 0.0]).is_none());
    }
}
