//! Verlet neighbour lists with a skin, built in O(N) from a cell grid that
//! knows about the shifted Lees-Edwards image rows.
//!
//! Two levels: the neighbour list proper (range `r_c + skin`) is built from the
//! grid, rarely; an inner list of the pairs near contact (range
//! `r_c + inner_skin`) is filtered from it whenever the inner skin is used up,
//! and is the one the pair loop reads. With stiff spheres almost every listed
//! pair is apart on almost every step, so a thin inner list does far less work
//! per step, and its rebuilds cost one pass over the outer list, not a grid
//! search. With `inner_skin = skin` there is one level.
//!
//! The list is half (each pair once, see [`holds`]) and stored as rows: the
//! outer partners of `i` are `outer_partner[outer_start[i]..outer_start[i +
//! 1]]`, in the order the grid search finds them, and the inner ones
//! `partner[start[i]..end[i]]`, each chunk's inner rows in that chunk's span
//! of the outer list ([`InnerRows`]). Per-pair contact history lives in a
//! plain vector parallel to `partner` and is carried over on a rebuild by
//! looking each new partner up in the old row (rows hold a handful of
//! partners), so no hash map is touched on the hot path. Rows are built in
//! fixed chunks of particles ([`chunk_len`]), spread over the team when it
//! has helpers; the list does not depend on the number of threads.

use crate::cell::LeesEdwardsCell;
use crate::forces::chunk_len;
use crate::team::Team;
use glam::DVec3;
use std::ops::Range;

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

/// Whether a neighbour range of `list_range` fits `cell`: below half its
/// smallest edge, so that a pair in range is in range through one image only.
fn fits(list_range: f64, cell: &LeesEdwardsCell) -> Result<(), CellTooSmall> {
    let half_edge = 0.5 * cell.length.min_element();
    if list_range >= half_edge {
        return Err(CellTooSmall {
            list_range,
            half_edge,
        });
    }
    Ok(())
}

/// Whether row `i` of a half list over `n` particles holds the pair `(i, j)`.
///
/// Each pair sits in exactly one row: the one from which the other index lies
/// less than half way round, counting up modulo `n` (a tie goes to the lower
/// index). With the particles in spatial order (slabs along z), a pair across
/// the periodic wrap in z sits in the high row. So when threads take
/// contiguous blocks, each reads the other's particles across one face of
/// its block; with rows holding only `j > i`, the first thread read across
/// both faces and the last one paid for it, its lines taken back at its next
/// drift.
#[inline(always)]
pub fn holds(i: usize, j: usize, n: usize) -> bool {
    let ahead = if j > i { j - i } else { j + n - i };
    // `|` and `&`, not `||` and `&&`: no branch (the grid search asks this
    // of every candidate, and half the answers are no).
    (2 * ahead < n) | ((2 * ahead == n) & (j > i))
}

/// The pair `{i, j}` of `n` particles as `(row, partner)`: the row that
/// [`holds`] it first.
#[inline(always)]
pub fn as_held(i: usize, j: usize, n: usize) -> (usize, usize) {
    if holds(i, j, n) { (i, j) } else { (j, i) }
}

/// Half Verlet lists in compressed-row form, outer and inner, with the
/// bookkeeping that decides when each must be rebuilt.
#[derive(Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct VerletList {
    /// Largest centre distance at which any pair interacts.
    pub interaction_range: f64,
    /// Extra distance kept in the outer list so it stays valid for many steps.
    pub skin: f64,
    /// Extra distance kept in the inner list (at most `skin`).
    pub inner_skin: f64,
    /// The inner list's rows: the pairs the pair loop visits.
    #[serde(flatten)]
    pub inner: InnerRows,
    /// Row starts of the outer list.
    pub outer_start: Vec<u32>,
    /// Partners of each outer row.
    pub outer_partner: Vec<u32>,
    /// Peculiar displacement of each particle since the last inner build,
    /// unless [`fresh`](Self::fresh).
    pub displacement: Vec<DVec3>,
    /// Set by an inner build instead of zeroing `displacement` (at N = 64000
    /// that took 83 us per build, serial): the entries count as zero, and
    /// the next drift overwrites them. See
    /// [`displacements`](Self::displacements).
    #[serde(default)]
    pub fresh: bool,
    /// Largest squared entry of `displacement`, kept up to date by whoever
    /// moves the particles.
    pub largest_displacement_sq: f64,
    /// Time since the last inner build.
    pub age: f64,
    /// Bound on how far any pair's separation has changed between the outer
    /// build and the last inner build.
    pub outer_drift: f64,
    /// How many times the outer list has been built from the grid.
    pub builds: u64,
    /// How many times the inner list has been built.
    pub inner_builds: u64,
    /// Set by [`invalidate`](Self::invalidate): the particles were moved
    /// from outside, so both lists must be built anew.
    #[serde(default)]
    pub invalid: bool,
    /// Whether each chunk's inner rows lie in that chunk's span of the
    /// outer list ([`InnerRows`]): set by every inner build; not by a
    /// renumbering, nor by a saved list read back.
    #[serde(skip)]
    pub in_spans: bool,
}

/// The rows of the inner list (see [`holds`]), in the slots of its
/// `partner` and `owner` columns (and of the pair histories beside them).
///
/// Row `i` is `partner[start[i]..end[i]]`. An inner row is part of the
/// outer row, so the rows of each chunk of particles ([`chunk_len`]) fit
/// in the slots that chunk's outer rows fill: an inner build puts them
/// there, one after the other from the first slot, and leaves the rest of
/// the span unused. So a chunk's rows can be built again without moving
/// any other chunk's: each member of the step job rebuilds its own chunks'
/// rows, in place and alone ([`VerletList::refilter_chunk`]).
#[derive(Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct InnerRows {
    /// Where each row's partners begin, one per particle.
    pub start: Vec<u32>,
    /// Where each row's partners end (a list saved before rows had ends
    /// has none; [`VerletList::index_owners`] fills them).
    #[serde(default)]
    pub end: Vec<u32>,
    /// The partners, by slot.
    pub partner: Vec<u32>,
    /// The row of each slot's pair (row `i` over its partners), so that the
    /// pair loop runs over a chunk's pairs in one flat loop, not a short
    /// loop per row whose exit the processor cannot predict. Derived from
    /// the rows; not saved (see [`VerletList::index_owners`]).
    #[serde(skip)]
    pub owner: Vec<u32>,
}

crate::refill::refilled_clone!(InnerRows {
    start,
    end,
    partner,
    owner,
});

crate::refill::refilled_clone!(VerletList {
    interaction_range,
    skin,
    inner_skin,
    inner,
    outer_start,
    outer_partner,
    displacement,
    fresh,
    largest_displacement_sq,
    age,
    outer_drift,
    builds,
    inner_builds,
    invalid,
    in_spans,
});

impl VerletList {
    /// Empty lists for the given interaction range and skins (`inner_skin`
    /// is capped at `skin`).
    pub fn new(interaction_range: f64, skin: f64, inner_skin: f64) -> Self {
        Self {
            interaction_range,
            skin,
            inner_skin: inner_skin.min(skin),
            ..Self::default()
        }
    }

    /// `interaction_range + skin`: the outer list's range.
    pub fn list_range(&self) -> f64 {
        self.interaction_range + self.skin
    }

    /// `interaction_range + inner_skin`: the inner list's range.
    pub fn inner_range(&self) -> f64 {
        self.interaction_range + self.inner_skin
    }

    /// Number of pairs in the inner list.
    pub fn pairs(&self) -> usize {
        let rows = self.inner.start.iter().zip(&self.inner.end);
        rows.map(|(&s, &e)| (e - s) as usize).sum()
    }

    /// Slots of the inner list's columns, used or not: the length of the
    /// pair histories beside them.
    pub fn slots(&self) -> usize {
        self.inner.partner.len()
    }

    /// Partners of particle `i`.
    pub fn partners(&self, i: usize) -> &[u32] {
        self.inner.partners(i)
    }

    /// Fill the inner rows' [`owner`](InnerRows::owner) column (after a
    /// renumbering, and after a saved list is read back; a build fills it as
    /// it goes), and their ends if the list was saved without (its rows one
    /// after the other: `start` then had a last entry, the end of the last).
    pub fn index_owners(&mut self) {
        let rows = &mut self.inner;
        if rows.end.is_empty() && !rows.start.is_empty() {
            rows.end = rows.start[1..].to_vec();
            rows.start.pop();
        }
        rows.owner.clear();
        rows.owner.resize(rows.partner.len(), 0);
        for (i, (&s, &e)) in rows.start.iter().zip(&rows.end).enumerate() {
            rows.owner[s as usize..e as usize].fill(i as u32);
        }
    }

    /// Check that the list range fits the cell's minimum-image convention.
    pub fn check_fits(&self, cell: &LeesEdwardsCell) -> Result<(), CellTooSmall> {
        fits(self.list_range(), cell)
    }

    /// How far any pair's separation may have changed since the last inner
    /// build, for pairs whose y-separation is below `across`.
    ///
    /// With `D` the largest peculiar displacement of any particle and `T` the
    /// age of the inner list, two particles' separation has changed by at most
    /// `2D + shear_rate * T * (across + 2D)`: their own motion plus the mean
    /// flow across their y-separation.
    fn bound(largest_displacement_sq: f64, age: f64, shear_rate: f64, across: f64) -> f64 {
        let d_max = largest_displacement_sq.sqrt();
        2.0 * d_max + shear_rate.abs() * age * (across + 2.0 * d_max)
    }

    /// True when some pair outside the inner list may have come within the
    /// interaction range since its last build (the pair's y-separation is
    /// below `r_c + 2D` while it approaches).
    pub fn is_stale(&self, shear_rate: f64) -> bool {
        self.stale_after(self.largest_displacement_sq, self.age, shear_rate)
    }

    /// [`is_stale`](Self::is_stale) once the largest squared displacement
    /// and the age have become the given ones (for a pass that moves the
    /// particles while the list is lent out).
    pub fn stale_after(&self, largest_displacement_sq: f64, age: f64, shear_rate: f64) -> bool {
        if self.inner_builds == 0 || self.invalid {
            return true;
        }
        let bound = Self::bound(
            largest_displacement_sq,
            age,
            shear_rate,
            self.interaction_range,
        );
        // Written so that a NaN bound (e.g. after `invalidate`) counts as stale.
        bound >= self.inner_skin || bound.is_nan()
    }

    /// True when the outer list can no longer supply an inner list: some pair
    /// outside it may now be within the inner range. Outer pairs were at least
    /// `r_c + skin` apart at the outer build; they have since come closer by at
    /// most `outer_drift` plus the current epoch's bound (for y-separations
    /// below `r_c + skin`), so the outer list serves while that sum stays below
    /// `skin - inner_skin`.
    pub fn needs_grid(&self, shear_rate: f64) -> bool {
        let (d2, age) = (self.largest_displacement_sq, self.age);
        self.outer_drift_after(d2, age, shear_rate, self.outer_drift)
            .is_none()
    }

    /// If the outer list can still supply an inner list once the largest
    /// squared displacement, the age and the outer drift have become the
    /// given ones ([`needs_grid`](Self::needs_grid)), the outer drift after
    /// that inner build.
    pub fn outer_drift_after(
        &self,
        largest_displacement_sq: f64,
        age: f64,
        shear_rate: f64,
        outer_drift: f64,
    ) -> Option<f64> {
        if self.outer_start.is_empty() || self.invalid {
            return None;
        }
        let epoch = Self::bound(largest_displacement_sq, age, shear_rate, self.list_range());
        let drift = outer_drift + epoch;
        (drift <= self.skin - self.inner_skin).then_some(drift)
    }

    /// The displacements to add to, zeroed first if [`fresh`](Self::fresh).
    pub fn displacements(&mut self) -> &mut [DVec3] {
        if std::mem::take(&mut self.fresh) {
            self.displacement.fill(DVec3::ZERO);
        }
        &mut self.displacement
    }

    /// Force a rebuild, outer list included, at the next check (histories
    /// of listed pairs are kept).
    pub fn invalidate(&mut self) {
        self.invalid = true;
    }

    /// Rebuild both lists from the positions, carrying each surviving pair's
    /// history over.
    pub fn rebuild<H: Copy + Default + Send + Sync>(
        &mut self,
        cell: &LeesEdwardsCell,
        position: &[DVec3],
        history: &mut Vec<H>,
        team: &mut Team,
    ) {
        let grid = Grid::new(cell, self.list_range(), position);
        let outer = RowSearch::<()> {
            cell,
            position,
            r2: self.list_range().powi(2),
            old: None,
        }
        .all_rows(&Candidates::Grid(&grid), team);
        join(&outer, &mut self.outer_start, &mut self.outer_partner);
        self.outer_drift = 0.0;
        self.builds += 1;
        self.invalid = false;
        self.filter_inner(cell, position, history, team);
    }

    /// Rebuild the inner list from the outer one (see
    /// [`needs_grid`](Self::needs_grid) for when that is allowed).
    pub fn rebuild_inner<H: Copy + Default + Send + Sync>(
        &mut self,
        cell: &LeesEdwardsCell,
        position: &[DVec3],
        history: &mut Vec<H>,
        team: &mut Team,
    ) {
        let (d2, age) = (self.largest_displacement_sq, self.age);
        self.outer_drift = self
            .outer_drift_after(d2, age, cell.shear_rate, self.outer_drift)
            .unwrap_or(f64::INFINITY);
        self.filter_inner(cell, position, history, team);
    }

    fn filter_inner<H: Copy + Default + Send + Sync>(
        &mut self,
        cell: &LeesEdwardsCell,
        position: &[DVec3],
        history: &mut Vec<H>,
        team: &mut Team,
    ) {
        let n = position.len();
        let rows = &self.inner;
        let inner = RowSearch {
            cell,
            position,
            r2: self.inner_range().powi(2),
            old: (std::mem::size_of::<H>() != 0 && rows.start.len() == n)
                .then(|| OldRows::of(rows, history)),
        }
        .all_rows(
            &Candidates::Rows(&self.outer_start, &self.outer_partner),
            team,
        );
        self.inner.place(&inner, &self.outer_start, history);
        self.in_spans = true;
        self.displacement.resize(n, DVec3::ZERO);
        self.fresh = true;
        self.largest_displacement_sq = 0.0;
        self.age = 0.0;
        self.inner_builds += 1;
    }

    /// Build chunk `c`'s inner rows again from the outer list at these
    /// positions, in a member's block `rows` (holding the chunk) and its
    /// histories, carrying over those of pairs still listed: an inner build
    /// ([`rebuild_inner`](Self::rebuild_inner)) of that chunk alone, in
    /// place, for a list [`in_spans`](Self::in_spans). The list's
    /// bookkeeping of the build is the caller's.
    pub fn refilter_chunk<H: Copy + Default + Send + Sync>(
        &self,
        (cell, position): (&LeesEdwardsCell, &[DVec3]),
        c: usize,
        rows: &mut RowsMut<'_>,
        history: &mut [H],
    ) {
        let n = position.len();
        let len = chunk_len(n);
        let particles = c * len..((c + 1) * len).min(n);
        let built = RowSearch {
            cell,
            position,
            r2: self.inner_range().powi(2),
            old: (std::mem::size_of::<H>() != 0).then(|| OldRows::lent(rows, history)),
        }
        .rows(
            particles.clone(),
            &Candidates::Rows(&self.outer_start, &self.outer_partner),
        );
        rows.put(
            &built,
            particles.start,
            self.outer_start[particles.start],
            history,
        );
    }

    /// Follow a reordering of the particles (`new_of[old]` is the new index):
    /// the inner list keeps only pairs with a non-default history, renumbered,
    /// so the next [`rebuild`](Self::rebuild) (which must follow: the outer
    /// list is dropped) carries those histories over; a pair whose spheres
    /// change places in it has its history `swap`ped
    /// ([`ContactLaw::swapped`](crate::law::ContactLaw::swapped)). The
    /// displacements are permuted too.
    pub fn renumber<H: Copy + Default + PartialEq>(
        &mut self,
        new_of: &[u32],
        history: &mut Vec<H>,
        swap: impl Fn(H) -> H,
    ) {
        let n = new_of.len();
        let mut kept: Vec<(u32, u32, H)> = Vec::new();
        let rows = &mut self.inner;
        for (i, (&s, &e)) in rows.start.iter().zip(&rows.end).enumerate() {
            for k in s as usize..e as usize {
                if history[k] != H::default() {
                    let (a, b) = (new_of[i], new_of[rows.partner[k] as usize]);
                    let (row, other) = as_held(a as usize, b as usize, n);
                    let h = if row == a as usize {
                        history[k]
                    } else {
                        swap(history[k])
                    };
                    kept.push((row as u32, other as u32, h));
                }
            }
        }
        kept.sort_unstable_by_key(|&(a, b, _)| (a, b));
        let mut start = vec![0; n + 1];
        for &(a, _, _) in &kept {
            start[a as usize + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        rows.end = start[1..].to_vec();
        start.pop();
        rows.start = start;
        rows.partner = kept.iter().map(|&(_, b, _)| b).collect();
        self.index_owners();
        self.in_spans = false;
        *history = kept.iter().map(|&(_, _, h)| h).collect();
        self.outer_start.clear();
        self.outer_partner.clear();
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
        let rows = &self.inner;
        (rows.start.capacity()
            + rows.end.capacity()
            + rows.partner.capacity()
            + rows.owner.capacity()
            + self.outer_start.capacity()
            + self.outer_partner.capacity())
            * 4
            + self.displacement.capacity() * std::mem::size_of::<DVec3>()
    }
}

/// Rows of a range of particles: where each row ends (counted from the
/// range's first pair), the partners and their rows' particles, and the
/// histories carried over (empty when there is nothing to carry).
struct Rows<H> {
    end: Vec<u32>,
    partner: Vec<u32>,
    owner: Vec<u32>,
    history: Vec<H>,
}

/// Join the chunks' rows of the outer list into a whole list: row starts
/// and partners. The vectors are refilled, not replaced: a list of 64000
/// spheres spans hundreds of pages, and fresh ones cost a page fault each on
/// first touch (measured: a join took 62-78 us per build at N = 64000, most
/// of it that).
fn join<H>(chunks: &[Rows<H>], start: &mut Vec<u32>, partner: &mut Vec<u32>) {
    start.clear();
    start.push(0);
    partner.clear();
    for c in chunks {
        let base = partner.len() as u32;
        start.extend(c.end.iter().map(|e| base + e));
        partner.extend_from_slice(&c.partner);
    }
}

/// A block of the inner list's rows (the whole list, or a member's chunks),
/// and the slots from its first row's first on.
pub struct RowsMut<'a> {
    /// The rows' starts (slot numbers of the whole list).
    start: &'a mut [u32],
    /// The rows' ends.
    end: &'a mut [u32],
    /// The partners, from slot `first_slot` on.
    pub partner: &'a mut [u32],
    /// The rows of the pairs, from slot `first_slot` on.
    pub owner: &'a mut [u32],
    /// The block's first row (particle).
    first_row: usize,
    /// Its first slot.
    first_slot: usize,
}

impl<'a> RowsMut<'a> {
    /// The first `rows` rows of the block and its first `slots` slots, taken
    /// off its front (to lend them to a team member).
    pub fn split_off_front(&mut self, rows: usize, slots: usize) -> RowsMut<'a> {
        let rest = self;
        let (start, s_rest) = std::mem::take(&mut rest.start).split_at_mut(rows);
        let (end, e_rest) = std::mem::take(&mut rest.end).split_at_mut(rows);
        let (partner, p_rest) = std::mem::take(&mut rest.partner).split_at_mut(slots);
        let (owner, o_rest) = std::mem::take(&mut rest.owner).split_at_mut(slots);
        let first_slot = rest.first_slot;
        (rest.start, rest.end, rest.partner, rest.owner) = (s_rest, e_rest, p_rest, o_rest);
        let first_row = rest.first_row;
        rest.first_row += rows;
        rest.first_slot += slots;
        RowsMut {
            start,
            end,
            partner,
            owner,
            first_row,
            first_slot,
        }
    }

    /// The slots of the rows of `particles` (of this block), counted from
    /// the block's first slot.
    pub fn slots_of(&self, particles: Range<usize>) -> Range<usize> {
        let (r, s) = (particles.start - self.first_row, self.first_slot);
        let last = particles.end - self.first_row - 1;
        self.start[r] as usize - s..self.end[last] as usize - s
    }

    /// Put a chunk's rows, built for the particles from `first_row` on, in
    /// the block from slot `base` on (of the whole list), with their
    /// histories (`history`: the block's; default ones if none were carried).
    fn put<H: Copy + Default>(
        &mut self,
        rows: &Rows<H>,
        first_row: usize,
        base: u32,
        history: &mut [H],
    ) {
        let (r, s) = (first_row - self.first_row, base as usize - self.first_slot);
        let mut from = base;
        for (k, &e) in rows.end.iter().enumerate() {
            self.start[r + k] = from;
            from = base + e;
            self.end[r + k] = from;
        }
        let used = s..s + rows.partner.len();
        self.partner[used.clone()].copy_from_slice(&rows.partner);
        self.owner[used.clone()].copy_from_slice(&rows.owner);
        if rows.history.is_empty() {
            history[used].fill(H::default());
        } else {
            history[used].copy_from_slice(&rows.history);
        }
    }
}

impl InnerRows {
    /// Partners of particle `i`.
    fn partners(&self, i: usize) -> &[u32] {
        &self.partner[self.start[i] as usize..self.end[i] as usize]
    }

    /// The first slot of row `i` (for `i` = n, the number of slots): the
    /// bound between the slots of the rows before `i` and those after.
    pub fn first_slot(&self, i: usize) -> usize {
        self.start
            .get(i)
            .map_or(self.partner.len(), |&s| s as usize)
    }

    /// All the rows, lent.
    pub fn lend(&mut self) -> RowsMut<'_> {
        RowsMut {
            start: &mut self.start,
            end: &mut self.end,
            partner: &mut self.partner,
            owner: &mut self.owner,
            first_row: 0,
            first_slot: 0,
        }
    }

    /// Put each chunk's rows (`chunks`, built by [`RowSearch::all_rows`])
    /// in that chunk's span of the outer list (`spans`: its row starts),
    /// with their histories. The columns are resized, not refilled: the
    /// slots a build leaves unused are never read.
    fn place<H: Copy + Default>(
        &mut self,
        chunks: &[Rows<H>],
        spans: &[u32],
        history: &mut Vec<H>,
    ) {
        let n = spans.len() - 1;
        let slots = spans[n] as usize;
        self.partner.resize(slots, 0);
        self.owner.resize(slots, 0);
        history.resize(slots, H::default());
        self.start.resize(n, 0);
        self.end.resize(n, 0);
        let len = chunk_len(n);
        let mut all = self.lend();
        for (c, rows) in chunks.iter().enumerate() {
            all.put(rows, c * len, spans[c * len], history);
        }
    }
}

/// Where the candidate partners of a row come from.
enum Candidates<'a> {
    /// The grid bins around the particle.
    Grid(&'a Grid),
    /// The rows of a wider list: `(start, partner)`.
    Rows(&'a [u32], &'a [u32]),
}

/// What building rows reads: the positions, the squared range, the old list.
struct RowSearch<'a, H> {
    cell: &'a LeesEdwardsCell,
    position: &'a [DVec3],
    r2: f64,
    /// The old rows and histories, when histories are carried.
    old: Option<OldRows<'a, H>>,
}

/// A block of the inner list's rows as they were, and their histories.
struct OldRows<'a, H> {
    start: &'a [u32],
    end: &'a [u32],
    partner: &'a [u32],
    history: &'a [H],
    /// The block's first row and first slot.
    first_row: usize,
    first_slot: usize,
}

impl<'a, H> OldRows<'a, H> {
    /// The whole list's rows.
    fn of(rows: &'a InnerRows, history: &'a [H]) -> Self {
        Self {
            start: &rows.start,
            end: &rows.end,
            partner: &rows.partner,
            history,
            first_row: 0,
            first_slot: 0,
        }
    }

    /// A lent block's rows.
    fn lent(rows: &'a RowsMut<'_>, history: &'a [H]) -> Self {
        Self {
            start: rows.start,
            end: rows.end,
            partner: rows.partner,
            history,
            first_row: rows.first_row,
            first_slot: rows.first_slot,
        }
    }

    /// Row `i`'s partners and their histories.
    fn row(&self, i: usize) -> (&'a [u32], &'a [H]) {
        let k = i - self.first_row;
        let slots =
            self.start[k] as usize - self.first_slot..self.end[k] as usize - self.first_slot;
        (&self.partner[slots.clone()], &self.history[slots])
    }
}

impl<H: Copy + Default + Send + Sync> RowSearch<'_, H> {
    /// Every row, in fixed chunks (spread over the team when there are many).
    fn all_rows(&self, from: &Candidates<'_>, team: &mut Team) -> Vec<Rows<H>> {
        let n = self.position.len();
        let chunk = chunk_len(n);
        team.map((0..n.div_ceil(chunk)).collect(), |c| {
            self.rows(c * chunk..((c + 1) * chunk).min(n), from)
        })
    }

    fn rows(&self, range: std::ops::Range<usize>, from: &Candidates<'_>) -> Rows<H> {
        let mut end = Vec::with_capacity(range.len());
        // Room for every candidate of the outer rows (the inner filter never
        // grows it), or for a few partners per particle (the grid search
        // grows it when it must).
        let room = match from {
            Candidates::Rows(start, _) => (start[range.end] - start[range.start]) as usize,
            Candidates::Grid(_) => 4 * range.len() + 64,
        };
        let mut kept = Kept::with_room(room);
        let mut history = Vec::new();
        let mut stencil = Stencil::default();
        let images = self.cell.images();
        let n = self.position.len();
        for i in range {
            let ri = self.position[i];
            let first = kept.len;
            match from {
                Candidates::Grid(grid) => {
                    grid.stencil(grid.cell_of[i], &mut stencil);
                    for &(bins, image) in &stencil.runs {
                        let members = grid.members(bins);
                        // From the members' images next to `i`'s bin.
                        let from = ri - image;
                        kept.room(members.len());
                        for &j in members {
                            let d = from - self.position[j as usize];
                            let near = d.length_squared() < self.r2;
                            kept.offer(i, j, holds(i, j as usize, n) & near);
                        }
                    }
                }
                Candidates::Rows(start, partner) => {
                    let row = &partner[start[i] as usize..start[i + 1] as usize];
                    kept.room(row.len());
                    for &j in row {
                        let (d, _) = images.minimum_image(ri - self.position[j as usize]);
                        kept.offer(i, j, d.length_squared() < self.r2);
                    }
                }
            }
            if let Some(old) = &self.old {
                let (partners, histories) = old.row(i);
                for &j in &kept.partner[first..kept.len] {
                    let at = partners.iter().position(|&o| o == j);
                    history.push(at.map_or_else(H::default, |k| histories[k]));
                }
            }
            end.push(kept.len as u32);
        }
        kept.partner.truncate(kept.len);
        kept.owner.truncate(kept.len);
        Rows {
            end,
            partner: kept.partner,
            owner: kept.owner,
            history,
        }
    }
}

/// The pairs of a chunk's rows as their candidates are tested: each
/// candidate is written at the end and the end moves on only if it passed,
/// so that the search does not branch on the tests, whose answers a
/// processor cannot predict (in the grid search, half the candidates are
/// held by the other row and most of the rest are out of range; in the
/// inner filter, about two in three outer partners are out of the inner
/// range). Beyond `len`, the columns hold room and rejected candidates.
struct Kept {
    partner: Vec<u32>,
    owner: Vec<u32>,
    len: usize,
}

impl Kept {
    /// Room for `pairs` candidates to begin with.
    fn with_room(pairs: usize) -> Self {
        Self {
            partner: vec![0; pairs],
            owner: vec![0; pairs],
            len: 0,
        }
    }

    /// Room for `more` candidates after those kept.
    #[inline(always)]
    fn room(&mut self, more: usize) {
        if self.partner.len() < self.len + more {
            let room = (2 * self.partner.len()).max(self.len + more);
            self.partner.resize(room, 0);
            self.owner.resize(room, 0);
        }
    }

    /// Test the pair `(i, j)`: kept if `keep` (within the room made for it).
    #[inline(always)]
    fn offer(&mut self, i: usize, j: u32, keep: bool) {
        self.partner[self.len] = j;
        self.owner[self.len] = i as u32;
        self.len += keep as usize;
    }
}

/// A uniform grid of bins at least `range` wide; each bin's stencil of
/// neighbouring bins includes the shifted image rows across y = 0 and y = Ly.
struct Grid {
    cell_of: Vec<u32>,
    bin_start: Vec<u32>,
    bin_members: Vec<u32>,
    dims: [usize; 3],
    /// Bins an image row is shifted by, in x.
    shift: i64,
    /// The cell's edges and image offset.
    length: DVec3,
    offset: f64,
}

/// The bins next to one bin (27, or 30 for a row next to a sheared
/// boundary), as runs of bins next to each other in memory (each of the
/// stencil's nine rows of three or four bins is one run, or more where it
/// wraps round the cell), each with the vector from its members to their
/// images next to that bin. Bins are at least the list range wide and the
/// range is below half of every edge ([`VerletList::check_fits`]), so a pair
/// in range is in range through that image and no other: the search needs no
/// minimum-image test per candidate, and a bin reached twice (a grid of few
/// bins per edge) is reached through two different images, of which at most
/// one is near.
#[derive(Default)]
struct Stencil {
    of: Option<u32>,
    runs: Vec<([u32; 2], DVec3)>,
}

/// Bin `v` of an edge of `n` bins, wrapped into it, and how many edges the
/// wrap went down by (so bin `v` is that bin's image `k` edges up).
#[inline(always)]
fn wrapped(mut v: i64, n: usize) -> (usize, i64) {
    let (n, mut k) = (n as i64, 0);
    while v < 0 {
        v += n;
        k -= 1;
    }
    while v >= n {
        v -= n;
        k += 1;
    }
    (v as usize, k)
}

impl Grid {
    fn new(cell: &LeesEdwardsCell, range: f64, position: &[DVec3]) -> Self {
        let l = cell.length;
        // The stencil's images are the only near ones only then (a smaller
        // cell is refused before: `VerletList::check_fits`).
        if let Err(e) = fits(range, cell) {
            panic!("{e}");
        }
        // The shift below is that of an offset in [0, Lx) (the cell keeps it
        // there; a restored state is checked).
        assert!(
            (0.0..l.x).contains(&cell.offset),
            "image offset {} outside [0, Lx = {})",
            cell.offset,
            l.x
        );
        // Bins at least `range` wide, and no more per edge than a few more than
        // the cube root of N: a very dilute cell would otherwise ask for more
        // bins than memory holds (and wider bins are always correct).
        let most = ((2 * position.len()) as f64).cbrt().ceil() as usize + 3;
        let dims = [l.x, l.y, l.z].map(|e| ((e / range).floor() as usize).clamp(1, most));
        let [nx, ny, nz] = dims;
        let width = DVec3::new(l.x / nx as f64, l.y / ny as f64, l.z / nz as f64);
        let bins = nx * ny * nz;

        let cell_of: Vec<u32> = position
            .iter()
            .map(|r| {
                let b = |v: f64, w: f64, n: usize| ((v / w) as usize).min(n - 1);
                ((b(r.z, width.z, nz) * ny + b(r.y, width.y, ny)) * nx + b(r.x, width.x, nx)) as u32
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
        Self {
            cell_of,
            bin_start,
            bin_members,
            dims,
            // The offset is below `Lx`, but the quotient can round up to `nx`.
            shift: ((cell.offset / width.x).floor() as i64).min(nx as i64 - 1),
            length: l,
            offset: cell.offset,
        }
    }

    /// The members of bins `first..end`, bin after bin.
    #[inline]
    fn members(&self, [first, end]: [u32; 2]) -> &[u32] {
        &self.bin_members
            [self.bin_start[first as usize] as usize..self.bin_start[end as usize] as usize]
    }

    /// Fill `s` with the stencil of `bin` (kept if `s` already holds it).
    fn stencil(&self, bin: u32, s: &mut Stencil) {
        if s.of == Some(bin) {
            return;
        }
        let [nx, ny, nz] = self.dims;
        let b = bin as usize;
        let (x, y, z) = (
            (b % nx) as i64,
            ((b / nx) % ny) as i64,
            (b / (nx * ny)) as i64,
        );
        let l = self.length;
        s.of = Some(bin);
        s.runs.clear();
        for dz in -1..=1 {
            let (zz, kz) = wrapped(z + dz, nz);
            for dy in -1..=1 {
                let (yy, ky) = wrapped(y + dy, ny);
                // Row above the top (image above, shifted by +offset): partners sit
                // near x - offset. Row below the bottom: near x + offset.
                let (mut u, last) = match ky {
                    1 => (x - self.shift - 2, x - self.shift + 1),
                    -1 => (x + self.shift - 1, x + self.shift + 2),
                    _ => (x - 1, x + 1),
                };
                let row = (zz * ny + yy) * nx;
                while u <= last {
                    let (xx, kx) = wrapped(u, nx);
                    let run = ((last - u) as usize).min(nx - 1 - xx) + 1;
                    let image = DVec3::new(
                        ky as f64 * self.offset + kx as f64 * l.x,
                        ky as f64 * l.y,
                        kz as f64 * l.z,
                    );
                    s.runs
                        .push(([(row + xx) as u32, (row + xx + run) as u32], image));
                    u += run as i64;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forces::PARALLEL_MIN;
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

    /// The pairs of the inner list, sorted; checks that the owner column
    /// names each row's pairs, and that each chunk's rows follow one another
    /// in its span of the outer list from the span's first slot.
    fn listed(list: &VerletList, n: usize) -> Vec<(u32, u32)> {
        let rows = &list.inner;
        assert_eq!((rows.start.len(), rows.end.len()), (n, n));
        let mut pairs: Vec<(u32, u32)> = (0..n)
            .flat_map(|i| {
                (rows.start[i] as usize..rows.end[i] as usize).map(move |k| {
                    assert_eq!(rows.owner[k] as usize, i, "owner column out of step");
                    ordered((i as u32, rows.partner[k]), n)
                })
            })
            .collect();
        if list.in_spans {
            let (len, spans) = (chunk_len(n), &list.outer_start);
            for i in 0..n {
                let (first, last) = (i % len == 0, i % len == len - 1 || i == n - 1);
                let chunk_end = spans[(i / len * len + len).min(n)];
                assert!(
                    rows.start[i] <= rows.end[i] && rows.end[i] <= chunk_end,
                    "row {i}"
                );
                assert!(!first || rows.start[i] == spans[i], "row {i}");
                assert!(last || rows.end[i] == rows.start[i + 1], "row {i}");
            }
        }
        pairs.sort_unstable();
        pairs
    }

    /// The pair `(i, j)` as `(lower, higher)`, after checking that row `i`
    /// is the one that should hold it.
    fn ordered((i, j): (u32, u32), n: usize) -> (u32, u32) {
        assert!(
            holds(i as usize, j as usize, n),
            "pair ({i}, {j}) in the wrong row"
        );
        (i.min(j), i.max(j))
    }

    /// Pairs of a row list as `(lower, higher)`, sorted (each checked to sit
    /// in its row).
    fn rows_of(start: &[u32], partner: &[u32]) -> Vec<(u32, u32)> {
        let n = start.len() - 1;
        let mut pairs: Vec<(u32, u32)> = (0..n)
            .flat_map(|i| {
                let row = start[i] as usize..start[i + 1] as usize;
                partner[row].iter().map(move |&j| ordered((i as u32, j), n))
            })
            .collect();
        pairs.sort_unstable();
        pairs
    }

    /// `n` points spread through a cubic cell at number density 0.5, its
    /// image offset at `offset` of the edge.
    fn scattered(n: usize, offset: f64) -> (LeesEdwardsCell, Vec<DVec3>) {
        let edge = (n as f64 / 0.5).cbrt();
        let mut cell = LeesEdwardsCell::new(DVec3::splat(edge), 1.0);
        cell.offset = offset * edge;
        let pos = (0..n)
            .map(|i| {
                let t = i as f64;
                DVec3::new(
                    (t * 0.618).fract(),
                    (t * 0.414).fract(),
                    (t * 0.732).fract(),
                ) * edge
            })
            .collect();
        (cell, pos)
    }

    /// Each listed pair with its history, sorted by pair.
    fn with_history<H: Copy>(list: &VerletList, hist: &[H], n: usize) -> Vec<((u32, u32), H)> {
        let mut out: Vec<((u32, u32), H)> = (0..n)
            .flat_map(|i| {
                let row = list.inner.start[i] as usize..list.inner.end[i] as usize;
                row.map(move |k| (ordered((i as u32, list.inner.partner[k]), n), hist[k]))
            })
            .collect();
        out.sort_unstable_by_key(|&(p, _)| p);
        out
    }

    /// Set the history of pair `(i, j)`, in whichever row holds it.
    fn set<H>(list: &VerletList, hist: &mut [H], (i, j): (u32, u32), h: H) {
        let n = list.inner.start.len();
        let (i, j) = as_held(i as usize, j as usize, n);
        let row = list.inner.start[i] as usize..list.inner.end[i] as usize;
        let k = row
            .clone()
            .find(|&k| list.inner.partner[k] as usize == j)
            .expect("pair listed");
        hist[k] = h;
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
            let mut list = VerletList::new(range, 0.0, 0.0);
            let mut hist: Vec<()> = Vec::new();
            list.rebuild(&cell, &pos, &mut hist, &mut Team::solo());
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
        let mut list = VerletList::new(1.0, 0.0, 0.0);
        let mut hist: Vec<u32> = Vec::new();
        list.rebuild(&cell, &pos, &mut hist, &mut Team::solo());
        (cell, pos, list, hist)
    }

    #[test]
    fn the_stencil_shift_is_below_the_bins_per_edge_for_an_offset_just_below_the_edge() {
        // 5.27 / 5 rounds down, so an offset one ulp below 5.27 divided by the
        // bin width rounds up to 5 bins.
        let mut cell = LeesEdwardsCell::new(DVec3::new(5.27, 6.0, 6.0), 1.0);
        cell.offset = 5.27f64.next_down();
        let width = 5.27 / 5.0;
        assert_eq!((cell.offset / width).floor(), 5.0);
        let position = [DVec3::splat(1.0), DVec3::splat(3.0)];
        let grid = Grid::new(&cell, 1.0, &position);
        assert_eq!((grid.dims[0], grid.shift), (5, 4));
    }

    #[test]
    fn history_survives_a_rebuild_for_pairs_still_listed() {
        let (cell, pos, mut list, mut hist) = three_in_contact();
        assert_eq!(listed(&list, 3), vec![(0, 1), (0, 2), (1, 2)]);
        for (pair, h) in [((0, 1), 10), ((0, 2), 20), ((1, 2), 30)] {
            set(&list, &mut hist, pair, h);
        }
        // Particle 2 moves away from both: pairs (0,2), (1,2) leave the list.
        let moved = vec![pos[0], pos[1], DVec3::new(4.0, 4.0, 4.0)];
        list.rebuild(&cell, &moved, &mut hist, &mut Team::solo());
        assert_eq!(with_history(&list, &hist, 3), vec![((0, 1), 10)]);
        // It comes back: the pair starts with fresh history.
        list.rebuild(&cell, &pos, &mut hist, &mut Team::solo());
        let back = with_history(&list, &hist, 3);
        assert_eq!(back, vec![((0, 1), 10), ((0, 2), 0), ((1, 2), 0)]);
    }

    #[test]
    fn history_follows_a_renumbering() {
        // Of three, a pair {i, i + 1 mod 3} is held by i. A swapped history
        // is marked by 1000 more.
        // New order: old 2, old 0, old 1 (a rotation: every pair is held by
        // the same sphere as before). Old (0,1) is new (1,2); old (1,2) is
        // new (0,2); old (0,2) is new (0,1).
        // New order: old 1, old 0, old 2 (a reflection: every pair changes
        // hands). Old (0,1) is new (0,1); old (1,2) is new (0,2).
        for (order, expect) in [
            ([2u32, 0, 1], [((0, 1), 0), ((0, 2), 30), ((1, 2), 10)]),
            ([1, 0, 2], [((0, 1), 1010), ((0, 2), 1030), ((1, 2), 0)]),
        ] {
            let (cell, pos, mut list, mut hist) = three_in_contact();
            set(&list, &mut hist, (0, 1), 10);
            set(&list, &mut hist, (1, 2), 30);
            let mut new_of = [0u32; 3];
            for (k, &o) in order.iter().enumerate() {
                new_of[o as usize] = k as u32;
            }
            list.renumber(&new_of, &mut hist, |h| h + 1000);
            // Only the pairs with a history are kept until the rebuild.
            assert_eq!(listed(&list, 3).len(), 2);
            let moved: Vec<DVec3> = order.iter().map(|&o| pos[o as usize]).collect();
            list.rebuild(&cell, &moved, &mut hist, &mut Team::solo());
            assert_eq!(with_history(&list, &hist, 3), expect.to_vec(), "{order:?}");
        }
    }

    #[test]
    fn chunked_parallel_build_lists_every_pair_and_carries_every_history() {
        // Enough particles for the parallel path, in a sheared cell.
        let n = 3 * PARALLEL_MIN + 11;
        let (cell, pos) = scattered(n, 0.37);
        let mut list = VerletList::new(1.0, 0.2, 0.2);
        let mut hist: Vec<u64> = Vec::new();
        list.rebuild(&cell, &pos, &mut hist, &mut Team::new(2));
        assert_eq!(listed(&list, n), all_pairs(&cell, &pos, list.list_range()));
        // Label every pair; a rebuild from the same positions keeps every label.
        for (k, h) in hist.iter_mut().enumerate() {
            *h = 1 + k as u64;
        }
        let before = with_history(&list, &hist, n);
        list.rebuild(&cell, &pos, &mut hist, &mut Team::new(2));
        assert_eq!(with_history(&list, &hist, n), before);
    }

    #[test]
    fn inner_list_filtered_from_the_outer_one_stays_exact_as_particles_move() {
        let n = 2000;
        let (mut cell, mut pos) = scattered(n, 0.61);
        let mut list = VerletList::new(1.0, 0.3, 0.05);
        let mut hist: Vec<u64> = Vec::new();
        list.rebuild(&cell, &pos, &mut hist, &mut Team::solo());
        assert_eq!(
            rows_of(&list.outer_start, &list.outer_partner),
            all_pairs(&cell, &pos, 1.3)
        );
        assert_eq!(listed(&list, n), all_pairs(&cell, &pos, 1.05));
        for (k, h) in hist.iter_mut().enumerate() {
            *h = 1 + k as u64;
        }
        let labels = with_history(&list, &hist, n);
        // Move every sphere by up to 0.01 and shear the cell a little: the
        // inner list is stale, the outer one still serves.
        for (i, r) in pos.iter_mut().enumerate() {
            let t = i as f64;
            let step = DVec3::new((t * 1.3).sin(), (t * 2.9).cos(), (t * 0.7).sin()) * 0.0057;
            let mut v = DVec3::ZERO;
            *r += step;
            list.displacement[i] = step;
            cell.wrap(r, &mut v);
        }
        list.largest_displacement_sq = 0.01f64.powi(2);
        list.age = 0.03;
        cell.advance(0.03);
        assert!(list.is_stale(1.0) && !list.needs_grid(1.0));
        list.rebuild_inner(&cell, &pos, &mut hist, &mut Team::solo());
        assert_eq!(listed(&list, n), all_pairs(&cell, &pos, 1.05));
        // A pair listed before and after keeps its label; a new pair starts at 0.
        let before: std::collections::HashMap<(u32, u32), u64> = labels.into_iter().collect();
        for (pair, h) in with_history(&list, &hist, n) {
            assert_eq!(h, before.get(&pair).copied().unwrap_or(0), "{pair:?}");
        }
        // The drift adds up: after enough epochs the outer list must be rebuilt.
        list.largest_displacement_sq = 0.1f64.powi(2);
        assert!(list.needs_grid(1.0));
    }

    #[test]
    fn a_list_saved_with_its_rows_one_after_the_other_reads_back_the_same_pairs() {
        // Before rows had ends, `start` had n + 1 entries and the rows filled
        // `partner` one after the other.
        let n = 2000;
        let (cell, pos) = scattered(n, 0.61);
        let mut list = VerletList::new(1.0, 0.3, 0.05);
        let mut hist: Vec<u64> = Vec::new();
        list.rebuild(&cell, &pos, &mut hist, &mut Team::solo());
        for (k, h) in hist.iter_mut().enumerate() {
            *h = 1 + k as u64;
        }
        let (mut start, mut partner, mut old_hist) = (vec![0u32], Vec::new(), Vec::new());
        for i in 0..n {
            let row = list.inner.start[i] as usize..list.inner.end[i] as usize;
            partner.extend_from_slice(&list.inner.partner[row.clone()]);
            old_hist.extend_from_slice(&hist[row]);
            start.push(partner.len() as u32);
        }
        let mut saved = serde_json::to_value(&list).expect("saved");
        saved["start"] = serde_json::json!(start);
        saved["partner"] = serde_json::json!(partner);
        saved.as_object_mut().expect("a map").remove("end");
        let mut back: VerletList = serde_json::from_value(saved).expect("read back");
        back.index_owners();
        assert!(!back.in_spans);
        assert_eq!(listed(&back, n), listed(&list, n));
        assert_eq!(
            with_history(&back, &old_hist, n),
            with_history(&list, &hist, n)
        );
    }

    #[test]
    fn a_history_free_law_stores_nothing() {
        let cell = LeesEdwardsCell::new(DVec3::splat(6.0), 1.0);
        let pos = vec![DVec3::new(1.0, 1.0, 1.0), DVec3::new(1.5, 1.0, 1.0)];
        let mut list = VerletList::new(1.0, 0.2, 0.2);
        let mut hist: Vec<()> = Vec::new();
        list.rebuild(&cell, &pos, &mut hist, &mut Team::solo());
        assert_eq!(hist.len(), 1);
        assert_eq!(std::mem::size_of_val(hist.as_slice()), 0);
    }
}
