//! A sparse matrix whose sparsity pattern is fixed once, so values can be rewritten in place and
//! handed to clarabel's data update instead of building a new solver every step.

use clarabel::algebra::CscMatrix;

pub(crate) struct Pattern {
    rows: usize,
    cols: usize,
    entries: Vec<(usize, usize)>,
    /// Position in the CSC value array of each entry, in the order entries were added.
    csc_of: Vec<usize>,
    colptr: Vec<usize>,
    rowval: Vec<usize>,
}

impl Pattern {
    pub fn new(rows: usize, cols: usize) -> Self {
        Self { rows, cols, entries: Vec::new(), csc_of: Vec::new(), colptr: Vec::new(), rowval: Vec::new() }
    }

    /// Registers a structural entry; returns its id (index into the values vector).
    pub fn add(&mut self, row: usize, col: usize) -> usize {
        debug_assert!(row < self.rows && col < self.cols);
        self.entries.push((row, col));
        self.entries.len() - 1
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn finish(&mut self) {
        let mut order: Vec<usize> = (0..self.entries.len()).collect();
        order.sort_by_key(|&e| (self.entries[e].1, self.entries[e].0));
        self.csc_of = vec![0; order.len()];
        self.colptr = vec![0; self.cols + 1];
        self.rowval = Vec::with_capacity(order.len());
        for (pos, &e) in order.iter().enumerate() {
            let (r, c) = self.entries[e];
            assert!(
                pos == 0 || self.entries[order[pos - 1]] != (r, c),
                "duplicate entry ({r}, {c}) in a fixed pattern"
            );
            self.csc_of[e] = pos;
            self.rowval.push(r);
            self.colptr[c + 1] += 1;
        }
        for c in 0..self.cols {
            self.colptr[c + 1] += self.colptr[c];
        }
    }

    /// Values in entry order rearranged into CSC order, into `out`.
    pub fn scatter(&self, values: &[f64], out: &mut [f64]) {
        for (e, &v) in values.iter().enumerate() {
            out[self.csc_of[e]] = v;
        }
    }

    pub fn matrix(&self, values: &[f64]) -> CscMatrix<f64> {
        let mut nz = vec![0.0; values.len()];
        self.scatter(values, &mut nz);
        CscMatrix::new(self.rows, self.cols, self.colptr.clone(), self.rowval.clone(), nz)
    }
}
