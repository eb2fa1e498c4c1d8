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
//! The list is half (each pair once, `i < j`) and stored as compressed rows:
//! the partners of `i` are `partner[start[i]..start[i + 1]]`, in the order the
//! grid search finds them. Per-pair contact history lives in a plain vector
//! parallel to `partner` and is carried over on a rebuild by looking each new
//! partner up in the old row (rows hold a handful of partners), so no hash map
//! is touched on the hot path. Rows are built in fixed chunks of particles
//! ([`chunk_len`]), spread over the team when it has helpers; the list does
//! not depend on the number of threads.

use crate::cell::LeesEdwardsCell;
use crate::forces::chunk_len;
use crate::team::Team;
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
    /// Row starts of the inner list, length `n + 1`.
    pub start: Vec<u32>,
    /// Partners of each inner row (see [`holds`]): the pairs the pair loop
    /// visits.
    pub partner: Vec<u32>,
    /// The `i` of each inner pair (row `i` repeated over its partners), so
    /// that the pair loop runs over pairs in one flat loop, not a short loop
    /// per row whose exit the processor cannot predict. Derived from `start`;
    /// not saved (see [`index_owners`](Self::index_owners)).
    #[serde(skip)]
    pub owner: Vec<u32>,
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
}

crate::refill::refilled_clone!(VerletList {
    interaction_range,
    skin,
    inner_skin,
    start,
    partner,
    owner,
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
        self.partner.len()
    }

    /// Partners of particle `i`.
    pub fn partners(&self, i: usize) -> &[u32] {
        &self.partner[self.start[i] as usize..self.start[i + 1] as usize]
    }

    /// Fill [`owner`](Self::owner) from the row starts (after a renumbering,
    /// and after a saved list is read back; a build fills it as it goes).
    pub fn index_owners(&mut self) {
        self.owner.clear();
        self.owner.reserve(self.partner.len());
        for (i, row) in self.start.windows(2).enumerate() {
            self.owner
                .extend(std::iter::repeat_n(i as u32, (row[1] - row[0]) as usize));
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
    fn epoch_bound(&self, shear_rate: f64, across: f64) -> f64 {
        Self::bound(self.largest_displacement_sq, self.age, shear_rate, across)
    }

    /// [`epoch_bound`](Self::epoch_bound) for a given `D^2` and `T`.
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
        if self.start.is_empty() || self.invalid {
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
        if self.outer_start.is_empty() || self.invalid {
            return true;
        }
        let drift = self.outer_drift + self.epoch_bound(shear_rate, self.list_range());
        drift > self.skin - self.inner_skin || drift.is_nan()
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
        join(&outer, &mut self.outer_start, &mut self.outer_partner, None);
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
        self.outer_drift += self.epoch_bound(cell.shear_rate, self.list_range());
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
        let inner = RowSearch {
            cell,
            position,
            r2: self.inner_range().powi(2),
            old: (std::mem::size_of::<H>() != 0 && self.start.len() == n + 1).then_some((
                &self.start[..],
                &self.partner[..],
                &history[..],
            )),
        }
        .all_rows(
            &Candidates::Rows(&self.outer_start, &self.outer_partner),
            team,
        );
        let carried = Some((&mut self.owner, history));
        join(&inner, &mut self.start, &mut self.partner, carried);
        self.displacement.resize(n, DVec3::ZERO);
        self.fresh = true;
        self.largest_displacement_sq = 0.0;
        self.age = 0.0;
        self.inner_builds += 1;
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
        for i in 0..self.start.len().saturating_sub(1) {
            for k in self.start[i] as usize..self.start[i + 1] as usize {
                if history[k] != H::default() {
                    let (a, b) = (new_of[i], new_of[self.partner[k] as usize]);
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
        self.start = vec![0; n + 1];
        for &(a, _, _) in &kept {
            self.start[a as usize + 1] += 1;
        }
        for i in 0..n {
            self.start[i + 1] += self.start[i];
        }
        self.partner = kept.iter().map(|&(_, b, _)| b).collect();
        self.index_owners();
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
        (self.start.capacity()
            + self.partner.capacity()
            + self.owner.capacity()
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

/// Join the chunks' rows into a whole list: row starts, partners, and, when
/// asked, each pair's row and histories (see the fields of [`VerletList`]).
/// The vectors are refilled, not replaced: a list of 64000 spheres spans
/// hundreds of pages, and fresh ones cost a page fault each on first touch
/// (measured: the join took 62-78 us per inner build at N = 64000, most of it
/// that).
fn join<H: Copy + Default>(
    chunks: &[Rows<H>],
    start: &mut Vec<u32>,
    partner: &mut Vec<u32>,
    carried: Option<(&mut Vec<u32>, &mut Vec<H>)>,
) {
    start.clear();
    start.push(0);
    partner.clear();
    for c in chunks {
        let base = partner.len() as u32;
        start.extend(c.end.iter().map(|e| base + e));
        partner.extend_from_slice(&c.partner);
    }
    if let Some((owner, history)) = carried {
        owner.clear();
        history.clear();
        for c in chunks {
            owner.extend_from_slice(&c.owner);
            history.extend_from_slice(&c.history);
        }
        history.resize(partner.len(), H::default());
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
    /// Old row starts, partners and histories, when histories are carried.
    old: Option<(&'a [u32], &'a [u32], &'a [H])>,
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
            if let Some((start, partner, old_history)) = self.old {
                let old = start[i] as usize..start[i + 1] as usize;
                for &j in &kept.partner[first..kept.len] {
                    let at = partner[old.clone()].iter().position(|&o| o == j);
                    history.push(at.map_or_else(H::default, |k| old_history[old.start + k]));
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

    /// The pairs of the inner list, sorted; checks that the flat owner
    /// column names the same pairs as the rows.
    fn listed(list: &VerletList, n: usize) -> Vec<(u32, u32)> {
        let pairs = rows_of(&list.start[..=n], &list.partner);
        let mut flat: Vec<(u32, u32)> = list
            .owner
            .iter()
            .copied()
            .zip(list.partner.iter().copied())
            .map(|pair| ordered(pair, n))
            .collect();
        flat.sort_unstable();
        assert_eq!(flat, pairs, "owner column out of step with the rows");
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
                let row = list.start[i] as usize..list.start[i + 1] as usize;
                row.map(move |k| (ordered((i as u32, list.partner[k]), n), hist[k]))
            })
            .collect();
        out.sort_unstable_by_key(|&(p, _)| p);
        out
    }

    /// Set the history of pair `(i, j)`, in whichever row holds it.
    fn set<H>(list: &VerletList, hist: &mut [H], (i, j): (u32, u32), h: H) {
        let n = list.start.len() - 1;
        let (i, j) = as_held(i as usize, j as usize, n);
        let row = list.start[i] as usize..list.start[i + 1] as usize;
        let k = row
            .clone()
            .find(|&k| list.partner[k] as usize == j)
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
