//! The periodic cell held in uniform shear by Lees-Edwards boundaries.
//!
//! Flow is along x, the gradient along y, vorticity along z; the mean flow is
//! `u_x = shear_rate * y`. The image row `n_s` cells above the primary cell is
//! displaced in x by `n_s * offset` and moves with `v_x + n_s * shear_rate * Ly`.
//! The offset is plain data (`delta(t) = shear_rate * Ly * t mod Lx`), advanced
//! every step, so a restart resumes it exactly.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// A fully periodic box `[0,Lx) x [0,Ly) x [0,Lz)` with Lees-Edwards images in y.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeesEdwardsCell {
    /// Edge lengths `(Lx, Ly, Lz)`.
    pub length: DVec3,
    /// Shear rate `du_x/dy`, in inverse time units.
    pub shear_rate: f64,
    /// Current x displacement of the image row above, in `[0, Lx)`.
    pub offset: f64,
}

impl LeesEdwardsCell {
    /// A cell with zero offset.
    pub fn new(length: DVec3, shear_rate: f64) -> Self {
        Self {
            length,
            shear_rate,
            offset: 0.0,
        }
    }

    /// Cell volume `Lx Ly Lz`.
    pub fn volume(&self) -> f64 {
        self.length.x * self.length.y * self.length.z
    }

    /// Velocity jump in x between an image row and the one below it: `shear_rate * Ly`.
    pub fn image_velocity(&self) -> f64 {
        self.shear_rate * self.length.y
    }

    /// Advance the image offset by `dt` of shear.
    pub fn advance(&mut self, dt: f64) {
        self.offset = wrap_into(self.offset + self.image_velocity() * dt, self.length.x);
    }

    /// Minimum image of a separation `d = r_i - r_j` of two particles in the
    /// cell: see [`Images::minimum_image`].
    #[inline(always)]
    pub fn minimum_image(&self, d: DVec3) -> (DVec3, f64) {
        self.images().minimum_image(d)
    }

    /// The geometry the minimum image needs, as a plain value: a pair loop
    /// that copies it keeps it in registers instead of re-reading the cell
    /// after every store.
    #[inline(always)]
    pub fn images(&self) -> Images {
        Images {
            length: self.length,
            half: 0.5 * self.length,
            offset: self.offset,
        }
    }

    /// Bring a particle that left the cell back in, applying the Lees-Edwards
    /// shift and velocity jump when it crosses `y = Ly` or `y = 0`.
    #[inline(always)]
    pub fn wrap(&self, r: &mut DVec3, v: &mut DVec3) {
        let l = self.length;
        if r.y >= l.y {
            r.y -= l.y;
            r.x -= self.offset;
            v.x -= self.image_velocity();
        } else if r.y < 0.0 {
            r.y += l.y;
            r.x += self.offset;
            v.x += self.image_velocity();
        }
        r.x = wrap_into(r.x, l.x);
        r.y = wrap_into(r.y, l.y);
        r.z = wrap_into(r.z, l.z);
    }

    /// Peculiar (deviatoric) velocity `c = v - shear_rate * y * e_x`.
    #[inline(always)]
    pub fn peculiar(&self, r: DVec3, v: DVec3) -> DVec3 {
        DVec3::new(v.x - self.shear_rate * r.y, v.y, v.z)
    }
}

/// Edge lengths, half lengths and the image offset of a [`LeesEdwardsCell`].
#[derive(Clone, Copy, Debug)]
pub struct Images {
    length: DVec3,
    half: DVec3,
    offset: f64,
}

impl Images {
    /// Minimum image of a separation `d = r_i - r_j` of two particles in the cell.
    ///
    /// Wraps y first (shifting x by the offset when it wraps), then x, then z.
    /// Returns the separation and the image row `n_s` of `j` that it refers to
    /// (`+1` above, `-1` below, `0` the same row): the relative velocity of the
    /// pair is `v_i - v_j - n_s * shear_rate * Ly * e_x`.
    #[inline(always)]
    pub fn minimum_image(&self, mut d: DVec3) -> (DVec3, f64) {
        let (l, half) = (self.length, self.half);
        let mut row = 0.0;
        if d.y > half.y {
            d.y -= l.y;
            d.x -= self.offset;
            row = 1.0;
        } else if d.y < -half.y {
            d.y += l.y;
            d.x += self.offset;
            row = -1.0;
        }
        d.x = nearest(d.x, l.x, half.x);
        d.z = nearest(d.z, l.z, half.z);
        (d, row)
    }
}

/// The image of `d` nearest zero, for `|d| < 2 l` (what separations of two
/// points in the cell, shifted by at most one offset, can be). Branches, not
/// `round`, which is a library call on baseline x86-64.
#[inline(always)]
fn nearest(mut d: f64, l: f64, half: f64) -> f64 {
    if d > half {
        d -= l;
        if d > half {
            d -= l;
        }
    } else if d < -half {
        d += l;
        if d < -half {
            d += l;
        }
    }
    d
}

/// `x mod l` in `[0, l)`, robust to the rounding that can make `rem_euclid` return `l`.
#[inline(always)]
fn wrap_into(x: f64, l: f64) -> f64 {
    if (0.0..l).contains(&x) {
        return x;
    }
    let w = x.rem_euclid(l);
    if w >= l { 0.0 } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell() -> LeesEdwardsCell {
        let mut c = LeesEdwardsCell::new(DVec3::new(5.0, 4.0, 3.0), 2.0);
        c.offset = 1.3;
        c
    }

    #[test]
    fn crossing_the_top_shifts_x_back_and_removes_the_velocity_jump() {
        let c = cell();
        let mut r = DVec3::new(2.0, 4.1, 1.0);
        let mut v = DVec3::new(8.0, 1.0, 0.0);
        c.wrap(&mut r, &mut v);
        assert!((r - DVec3::new(0.7, 0.1, 1.0)).length() < 1e-12, "{r}");
        assert!((v.x - (8.0 - 2.0 * 4.0)).abs() < 1e-12);
        // The peculiar velocity is continuous across the boundary.
        let before = DVec3::new(8.0 - 2.0 * 4.1, 1.0, 0.0);
        assert!((c.peculiar(r, v) - before).length() < 1e-12);
    }

    #[test]
    fn crossing_the_bottom_shifts_x_forward_and_adds_the_velocity_jump() {
        let c = cell();
        let mut r = DVec3::new(4.5, -0.2, 1.0);
        let mut v = DVec3::new(-0.4, -1.0, 0.0);
        c.wrap(&mut r, &mut v);
        // 4.5 + 1.3 = 5.8 -> 0.8 after the x wrap.
        assert!((r - DVec3::new(0.8, 3.8, 1.0)).length() < 1e-12, "{r}");
        assert!((v.x - (-0.4 + 8.0)).abs() < 1e-12);
    }

    #[test]
    fn minimum_image_across_the_sheared_boundary() {
        let c = cell();
        // j near the bottom, i near the top: j's image above sits at x_j + offset.
        let ri = DVec3::new(1.5, 3.9, 1.0);
        let rj = DVec3::new(0.1, 0.1, 1.0);
        let (d, row) = c.minimum_image(ri - rj);
        assert_eq!(row, 1.0);
        let image = rj + DVec3::new(c.offset, c.length.y, 0.0);
        assert!((d - (ri - image)).length() < 1e-12, "{d}");
    }

    #[test]
    fn nearest_image_matches_rounding() {
        for k in -400..=400 {
            let d = k as f64 * 0.0249;
            let l = 5.0;
            let expect = d - l * (d / l).round();
            assert!(
                (nearest(d, l, 0.5 * l) - expect).abs() < 1e-12
                    || (nearest(d, l, 0.5 * l).abs() - 2.5).abs() < 1e-12,
                "{d}"
            );
        }
    }

    #[test]
    fn offset_wraps_into_the_cell() {
        let mut c = cell();
        c.advance(1.0); // +8 -> 9.3 mod 5 = 4.3
        assert!((c.offset - 4.3).abs() < 1e-12);
    }
}
