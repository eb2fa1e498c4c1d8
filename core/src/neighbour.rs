//! Verlet neighbour list with a skin, built in O(N) from a cell grid that knows
//! about the shifted Lees-Edwards image rows.
//!
//! The list is half (each pair once, `i < j`) and stored as compressed rows:
//! the partners of `i` are `partner[start[i]..start[i + 1]]`, sorted. Per-pair
//! contact history lives in a plain vector parallel to `partner` and is carried
//! over on a rebuild by merging the sorted rows, so no hash map is touched on
//! the hot path.

use crate::cell::LeesEdwardsCell;
use glam::DVec3;

/// Why a neighbour list cannot be built for a cell.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "the neighbour range {list_range:.4} (interaction range plus skin) must be below half the \
     smallest cell edge {half_edge:.4}; use more particles or a shorter range"
)]
pub struct CellTooSmall {
    /// Interaction range plus skin.
    pub list_range: f64,
    /// Half the smallest cell edge.
    pub half_edge: f64,
}

/// A half Verlet list in compressed-row form, with the bookkeeping that decides
/// when it must be rebuilt.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct VerletList {
    /// Largest centre distance at which any pair interacts.
    pub interaction_range: f64,
    /// Extra distance kept in the list so it stays valid for several steps.
    pub skin: f64,
    /// Row starts, length `n + 1`.
    pub start: Vec<u32>,
    /// Partners `j > i` of each row, sorted.
    pub partner: Vec<u32>,
    /// Peculiar displacement of each particle since the last build.
    pub displacement: Vec<DVec3>,
    /// Largest squared entry of `displacement`, kept up to date by whoever
    /// moves the particles.
    pub largest_displacement_sq: f64,
    /// Time since the last build.
    pub age: f64,
    /// How many times the list has been built.
    pub builds: u64,
}

impl VerletList {
    /// An empty list for the given interaction range and skin.
    pub fn new(interaction_range: f64, skin: f64) -> Self {
        Self {
            interaction_range,
            skin,
            ..Self::default()
        }
    }

    /// `interaction_range + skin`.
    pub fn list_range(&self) -> f64 {
        self.interaction_range + self.skin
    }

    /// Number of listed pairs.
    pub fn pairs(&self) -> usize {
        self.partner.len()
    }

    /// Partners of particle `i`.
    pub fn partners(&self, i: usize) -> &[u32] {
        &self.partner[self.start[i] as usize..self.start[i + 1] as usize]
    }

    /// Check that the list range fits the cell's minimum-image convention.
    pub fn check_fits(&self, cell: &LeesEdwardsCell) -> Result<(), CellTooSmall> {
        let half_edge = 0.5 * cell.length.min_element();
        if self.list_range() >= half_edge {
            return Err(CellTooSmall {
                list_range: self.list_range(),
                half_edge,
            });
        }
        Ok(())
    }

    /// True when some pair outside the list may have come within the
    /// interaction range since the last build.
    ///
    /// With `D` the largest peculiar displacement of any particle and `T` the
    /// age of the list, two particles' separation has changed by at most
    /// `2D + shear_rate * T * (r_c + 2D)`: their own motion plus the mean flow
    /// across a y-separation that is below `r_c + 2D` while they approach.
    pub fn is_stale(&self, shear_rate: f64) -> bool {
        if self.start.is_empty() {
            return true;
        }
        let d_max = self.largest_displacement_sq.sqrt();
        let bound =
            2.0 * d_max + shear_rate.abs() * self.age * (self.interaction_range + 2.0 * d_max);
        // Written so that a NaN bound (e.g. after `invalidate`) counts as stale.
        bound >= self.skin || bound.is_nan()
    }

    /// Force a rebuild at the next check (histories of listed pairs are kept).
    pub fn invalidate(&mut self) {
        self.largest_displacement_sq = f64::INFINITY;
    }

    /// Rebuild from the positions, carrying each surviving pair's history over.
    pub fn rebuild<H: Copy + Default>(
        &mut self,
        cell: &LeesEdwardsCell,
        position: &[DVec3],
        history: &mut Vec<H>,
    ) {
        let old_start = std::mem::take(&mut self.start);
        let old_partner = std::mem::take(&mut self.partner);
        self.build(cell, position);
        if std::mem::size_of::<H>() != 0 {
            *history = carry_history(
                &old_start,
                &old_partner,
                history,
                &self.start,
                &self.partner,
            );
        } else {
            history.clear();
            history.resize(self.partner.len(), H::default());
        }
        self.displacement.clear();
        self.displacement.resize(position.len(), DVec3::ZERO);
        self.largest_displacement_sq = 0.0;
        self.age = 0.0;
        self.builds += 1;
    }

    fn build(&mut self, cell: &LeesEdwardsCell, position: &[DVec3]) {
        let grid = Grid::new(cell, self.list_range(), position);
        let r2_list = self.list_range().powi(2);
        let n = position.len();
        self.start.clear();
        self.start.reserve(n + 1);
        self.start.push(0);
        let mut row: Vec<u32> = Vec::new();
        for (i, &ri) in position.iter().enumerate() {
            row.clear();
            for &c in &grid.stencil[grid.cell_of[i] as usize] {
                for &j in grid.members(c as usize) {
                    if (j as usize) > i {
                        let (d, _) = cell.minimum_image(ri - position[j as usize]);
                        if d.length_squared() < r2_list {
                            row.push(j);
                        }
                    }
                }
            }
            row.sort_unstable();
            self.partner.extend_from_slice(&row);
            self.start.push(self.partner.len() as u32);
        }
    }

    /// Follow a reordering of the particles (`new_of[old]` is the new index):
    /// the list keeps only pairs with a non-default history, renumbered, so
    /// the next [`rebuild`](Self::rebuild) carries those histories over. The
    /// displacements are permuted too.
    pub fn renumber<H: Copy + Default + PartialEq>(
        &mut self,
        new_of: &[u32],
        history: &mut Vec<H>,
    ) {
        let mut kept: Vec<(u32, u32, H)> = Vec::new();
        for i in 0..self.start.len().saturating_sub(1) {
            for k in self.start[i] as usize..self.start[i + 1] as usize {
                if history[k] != H::default() {
                    let (a, b) = (new_of[i], new_of[self.partner[k] as usize]);
                    kept.push((a.min(b), a.max(b), history[k]));
                }
            }
        }
        kept.sort_unstable_by_key(|&(a, b, _)| (a, b));
        let n = new_of.len();
        self.start = vec![0; n + 1];
        for &(a, _, _) in &kept {
            self.start[a as usize + 1] += 1;
        }
        for i in 0..n {
            self.start[i + 1] += self.start[i];
        }
        self.partner = kept.iter().map(|&(_, b, _)| b).collect();
        *history = kept.iter().map(|&(_, _, h)| h).collect();
        let mut moved = vec![DVec3::ZERO; n];
        for (old, d) in self.displacement.iter().enumerate() {
            moved[new_of[old] as usize] = *d;
        }
        self.displacement = moved;
    }

    /// An order of the particles by grid bin, so that neighbours in space are
    /// near in memory.
    pub fn spatial_order(&self, cell: &LeesEdwardsCell, position: &[DVec3]) -> Vec<u32> {
        let grid = Grid::new(cell, self.list_range(), position);
        grid.bin_members
    }

    /// Bytes held by the list (capacity), for memory reports.
    pub fn heap_bytes(&self) -> usize {
        (self.start.capacity() + self.partner.capacity()) * 4
            + self.displacement.capacity() * std::mem::size_of::<DVec3>()
    }
}

/// Merge old rows into new ones: a pair present in both keeps its history.
fn carry_history<H: Copy + Default>(
    old_start: &[u32],
    old_partner: &[u32],
    old: &[H],
    start: &[u32],
    partner: &[u32],
) -> Vec<H> {
    let mut new = vec![H::default(); partner.len()];
    if old_start.is_empty() {
        return new;
    }
    for i in 0..start.len() - 1 {
        let (mut a, a_end) = (old_start[i] as usize, old_start[i + 1] as usize);
        for k in start[i] as usize..start[i + 1] as usize {
            while a < a_end && old_partner[a] < partner[k] {
                a += 1;
            }
            if a < a_end && old_partner[a] == partner[k] {
                new[k] = old[a];
            }
        }
    }
    new
}

/// A uniform grid of bins at least `range` wide, with each bin's stencil of
/// neighbouring bins (the shifted rows across y = 0 and y = Ly included).
struct Grid {
    cell_of: Vec<u32>,
    bin_start: Vec<u32>,
    bin_members: Vec<u32>,
    stencil: Vec<Vec<u32>>,
}

impl Grid {
    fn new(cell: &LeesEdwardsCell, range: f64, position: &[DVec3]) -> Self {
        let l = cell.length;
        // Bins at least `range` wide, and no more per edge than a few more than
        // the cube root of N: a very dilute cell would otherwise ask for more
        // bins than memory holds (and wider bins are always correct).
        let most = ((2 * position.len()) as f64).cbrt().ceil() as usize + 3;
        let dims = [l.x, l.y, l.z].map(|e| ((e / range).floor() as usize).clamp(1, most));
        let [nx, ny, nz] = dims;
        let width = DVec3::new(l.x / nx as f64, l.y / ny as f64, l.z / nz as f64);
        let index = |x: usize, y: usize, z: usize| (z * ny + y) * nx + x;
        let bins = nx * ny * nz;

        let cell_of: Vec<u32> = position
            .iter()
            .map(|r| {
                let b = |v: f64, w: f64, n: usize| ((v / w) as usize).min(n - 1);
                index(
                    b(r.x, width.x, nx),
                    b(r.y, width.y, ny),
                    b(r.z, width.z, nz),
                ) as u32
            })
            .collect();
        let mut bin_start = vec![0u32; bins + 1];
        for &c in &cell_of {
            bin_start[c as usize + 1] += 1;
        }
        for b in 0..bins {
            bin_start[b + 1] += bin_start[b];
        }
        let mut fill = bin_start.clone();
        let mut bin_members = vec![0u32; position.len()];
        for (i, &c) in cell_of.iter().enumerate() {
            bin_members[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }

        // Bins an image row is shifted by, in x.
        let shift = (cell.offset / width.x).floor() as i64;
        let wrap = |v: i64, n: usize| v.rem_euclid(n as i64) as usize;
        let mut stencil = Vec::with_capacity(bins);
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let mut s = Vec::with_capacity(45);
                    for dy in -1i64..=1 {
                        let yy = y as i64 + dy;
                        // Row above the top (image above, shifted by +offset): partners sit
                        // near x - offset. Row below the bottom: near x + offset.
                        let (centre, xs) = if yy >= ny as i64 {
                            (x as i64 - shift, -2i64..=1)
                        } else if yy < 0 {
                            (x as i64 + shift, -1i64..=2)
                        } else {
                            (x as i64, -1i64..=1)
                        };
                        for dx in xs {
                            for dz in -1i64..=1 {
                                s.push(index(
                                    wrap(centre + dx, nx),
                                    wrap(yy, ny),
                                    wrap(z as i64 + dz, nz),
                                ) as u32);
                            }
                        }
                    }
                    s.sort_unstable();
                    s.dedup();
                    stencil.push(s);
                }
            }
        }
        Self {
            cell_of,
            bin_start,
            bin_members,
            stencil,
        }
    }

    fn members(&self, bin: usize) -> &[u32] {
        &self.bin_members[self.bin_start[bin] as usize..self.bin_start[bin + 1] as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn all_pairs(cell: &LeesEdwardsCell, pos: &[DVec3], range: f64) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                if cell.minimum_image(pos[i] - pos[j]).0.length() < range {
                    out.push((i as u32, j as u32));
                }
            }
        }
        out
    }

    fn listed(list: &VerletList, n: usize) -> Vec<(u32, u32)> {
        (0..n)
            .flat_map(|i| list.partners(i).iter().map(move |&j| (i as u32, j)))
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 200,
            rng_seed: proptest::test_runner::RngSeed::Fixed(20261214),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]
        #[test]
        fn finds_exactly_the_all_pairs_minimum_image_set(
            edges in (4.0f64..9.0, 4.0f64..9.0, 4.0f64..9.0),
            offset_frac in 0.0f64..1.0,
            range in 0.5f64..1.9,
            unit in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0), 2..150),
        ) {
            let length = DVec3::new(edges.0, edges.1, edges.2);
            let mut cell = LeesEdwardsCell::new(length, 1.0);
            cell.offset = offset_frac * length.x;
            let pos: Vec<DVec3> = unit.iter().map(|&(a, b, c)| DVec3::new(a, b, c) * length).collect();
            let mut list = VerletList::new(range, 0.0);
            let mut hist: Vec<()> = Vec::new();
            list.rebuild(&cell, &pos, &mut hist);
            prop_assert_eq!(listed(&list, pos.len()), all_pairs(&cell, &pos, range));
        }
    }

    /// Three spheres all within range 1 of each other, listed.
    fn three_in_contact() -> (LeesEdwardsCell, Vec<DVec3>, VerletList, Vec<u32>) {
        let cell = LeesEdwardsCell::new(DVec3::splat(6.0), 1.0);
        let pos = vec![
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(1.9, 1.0, 1.0),
            DVec3::new(1.5, 1.7, 1.0),
        ];
        let mut list = VerletList::new(1.0, 0.0);
        let mut hist: Vec<u32> = Vec::new();
        list.rebuild(&cell, &pos, &mut hist);
        (cell, pos, list, hist)
    }

    #[test]
    fn history_survives_a_rebuild_for_pairs_still_listed() {
        let (cell, pos, mut list, mut hist) = three_in_contact();
        assert_eq!(listed(&list, 3), vec![(0, 1), (0, 2), (1, 2)]);
        hist.copy_from_slice(&[10, 20, 30]);
        // Particle 2 moves away from both: pairs (0,2), (1,2) leave the list.
        let moved = vec![pos[0], pos[1], DVec3::new(4.0, 4.0, 4.0)];
        list.rebuild(&cell, &moved, &mut hist);
        assert_eq!(listed(&list, 3), vec![(0, 1)]);
        assert_eq!(hist, vec![10]);
        // It comes back: the pair starts with fresh history.
        list.rebuild(&cell, &pos, &mut hist);
        assert_eq!(hist, vec![10, 0, 0]);
    }

    #[test]
    fn history_follows_a_renumbering() {
        let (cell, pos, mut list, mut hist) = three_in_contact();
        hist.copy_from_slice(&[10, 0, 30]); // pairs (0,1), (0,2), (1,2)
        // New order: old 2, old 0, old 1.
        let order = [2u32, 0, 1];
        let mut new_of = [0u32; 3];
        for (k, &o) in order.iter().enumerate() {
            new_of[o as usize] = k as u32;
        }
        list.renumber(&new_of, &mut hist);
        let moved: Vec<DVec3> = order.iter().map(|&o| pos[o as usize]).collect();
        list.rebuild(&cell, &moved, &mut hist);
        // Old (0,1) is new (1,2); old (1,2) is new (0,2); old (0,2) is new (0,1).
        assert_eq!(listed(&list, 3), vec![(0, 1), (0, 2), (1, 2)]);
        assert_eq!(hist, vec![0, 30, 10]);
    }

    #[test]
    fn a_history_free_law_stores_nothing() {
        let cell = LeesEdwardsCell::new(DVec3::splat(6.0), 1.0);
        let pos = vec![DVec3::new(1.0, 1.0, 1.0), DVec3::new(1.5, 1.0, 1.0)];
        let mut list = VerletList::new(1.0, 0.2);
        let mut hist: Vec<()> = Vec::new();
        list.rebuild(&cell, &pos, &mut hist);
        assert_eq!(hist.len(), 1);
        assert_eq!(std::mem::size_of_val(hist.as_slice()), 0);
    }
}
