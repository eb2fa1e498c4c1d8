//! Trajectories for OVITO and friends: LAMMPS text dumps (`lammps_dump`) and
//! extended XYZ (`extxyz`), a frame at the start of production and every
//! `every` steps after it (and, if asked, every `every` steps of the warm-up
//! before it), streamed into a file in the run's output folder
//! ([`Stream`]).
//!
//! ```toml
//! [[observers]]
//! type = "lammps_dump"     # or "extxyz"
//! every = 1000             # steps between frames (required)
//! file = "dump.lammpstrj"  # optional; "trajectory.extxyz" for extxyz
//! warmup = true            # optional (default false): frames of the warm-up too
//! ```
//!
//! **The cell.** The orthogonal Lees-Edwards cell with its image rows shifted
//! by the offset `delta` is the same lattice as the tilted (triclinic) cell
//! `a = (Lx, 0, 0)`, `b = (xy, Ly, 0)`, `c = (0, 0, Lz)` with `xy = delta`
//! folded into `[-Lx/2, Lx/2)` (a shift by `delta - Lx` is the shift by
//! `delta` seen from the next periodic image in x). Both formats describe the
//! cell that way ([`TiltedCell`]), so a viewer draws the sheared cell and finds
//! neighbours across the sheared boundary; the LAMMPS header gives the
//! enclosing box, `xlo_bound = xlo + min(0, xy)` and `xhi_bound = xhi + max(0, xy)`
//! (the general `min(0, xy, xz, xy + xz)` with `xz = yz = 0`).
//!
//! **Positions.** A point of the orthogonal cell lies in the tilted one only
//! when `0 <= x - (xy/Ly) y < Lx`; otherwise it is moved by `Lx` (a true
//! periodic image) so that it does, and viewers see every atom inside the cell.
//!
//! **Columns.** `id type x y z vx vy vz radius fx fy fz` (LAMMPS) and
//! `species:S:1:pos:R:3:velo:R:3:radius:R:1:force:R:3` (extended XYZ; species
//! `X`, with `Time`, `Step` and `pbc="T T T"` on the comment line); with a
//! law that spins the spheres, then the angular velocity, `omegax omegay
//! omegaz` (LAMMPS's names, which OVITO reads as the angular velocity) and
//! `omega:R:3`. Velocities
//! are in the laboratory frame (mean flow included); forces are each
//! particle's total. Numbers are written in the shortest form that reads back
//! to the same bits.
//!
//! Each frame is flushed as it is written, so a killed run leaves whole
//! frames. A write error stops the trajectory (cutting off the frame it
//! broke) and fails the run ([`Observer::failure`]).
//!
//! **Checkpoints.** The file is emptied when a run starts from its first
//! step ([`Observer::start`]), not when the scene is read, and a checkpoint
//! holds its length: a run resumed from a checkpoint cuts the file back to
//! that length when it goes on (dropping the frames written after the
//! checkpoint by the run that stopped; not when the checkpoint is restored,
//! so that a refused resume leaves the file as it was) and appends, so the
//! file ends up as an uninterrupted run writes it. A file shorter than at the
//! checkpoint (changed since, or not in the folder the run resumes into) is
//! refused.

use crate::stream::Stream;
use serde::{Deserialize, Serialize};
use shearcell_core::DVec3;
use shearcell_core::cell::LeesEdwardsCell;
use shearcell_core::observer::{Observer, ObserverContext, ObserverSpec, Report, Sample};
use std::io::{self, Write};

/// The settings both trajectory formats take.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectorySpec {
    /// Steps between frames (at least 1).
    pub every: u64,
    /// File name in the output folder (a plain name, no folders).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// Frames during the warm-up too (at warm-up steps that are multiples
    /// of `every`), to watch the start melt and shear.
    #[serde(default)]
    pub warmup: bool,
}

/// Scene entry `[[observers]] type = "lammps_dump"`: a LAMMPS text dump.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(transparent)]
pub struct LammpsDumpSpec(pub TrajectorySpec);

/// Scene entry `[[observers]] type = "extxyz"`: extended XYZ.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ExtXyzSpec(pub TrajectorySpec);

#[typetag::serde(name = "lammps_dump")]
impl ObserverSpec for LammpsDumpSpec {
    fn build(&self, ctx: &ObserverContext) -> Box<dyn Observer> {
        Box::new(Trajectory::open(
            "lammps_dump",
            &self.0,
            "dump.lammpstrj",
            ctx,
            lammps_frame,
        ))
    }
}

#[typetag::serde(name = "extxyz")]
impl ObserverSpec for ExtXyzSpec {
    fn build(&self, ctx: &ObserverContext) -> Box<dyn Observer> {
        Box::new(Trajectory::open(
            "extxyz",
            &self.0,
            "trajectory.extxyz",
            ctx,
            extxyz_frame,
        ))
    }
}

/// The Lees-Edwards cell described as a tilted cell with lattice vectors
/// `a = (Lx, 0, 0)`, `b = (xy, Ly, 0)`, `c = (0, 0, Lz)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TiltedCell {
    /// Edge lengths `(Lx, Ly, Lz)`.
    pub length: DVec3,
    /// The tilt: the Lees-Edwards offset folded into `[-Lx/2, Lx/2)`.
    pub xy: f64,
}

impl TiltedCell {
    /// The tilted description of a Lees-Edwards cell.
    pub fn of(cell: &LeesEdwardsCell) -> Self {
        let lx = cell.length.x;
        Self {
            length: cell.length,
            xy: cell.offset - lx * (cell.offset / lx + 0.5).floor(),
        }
    }

    /// The lattice vectors `a`, `b`, `c`.
    pub fn lattice(&self) -> [DVec3; 3] {
        let l = self.length;
        [
            DVec3::new(l.x, 0.0, 0.0),
            DVec3::new(self.xy, l.y, 0.0),
            DVec3::new(0.0, 0.0, l.z),
        ]
    }

    /// The three lines of a LAMMPS `BOX BOUNDS xy xz yz` header:
    /// `xlo_bound xhi_bound xy`, `ylo_bound yhi_bound xz`, `zlo_bound zhi_bound yz`.
    pub fn lammps_bounds(&self) -> [[f64; 3]; 3] {
        let (l, xy) = (self.length, self.xy);
        [
            [xy.min(0.0), l.x + xy.max(0.0), xy],
            [0.0, l.y, 0.0],
            [0.0, l.z, 0.0],
        ]
    }

    /// A position of the orthogonal cell, moved by a multiple of `Lx` so that
    /// it lies in the tilted cell: `0 <= x - (xy/Ly) y < Lx`.
    pub fn wrap(&self, r: DVec3) -> DVec3 {
        let l = self.length;
        let along_a = (r.x - self.xy * r.y / l.y) / l.x;
        DVec3::new(r.x - l.x * along_a.floor(), r.y, r.z)
    }
}

/// Writes one frame in a format.
type FrameWriter = fn(&mut dyn Write, &Sample<'_>, &TiltedCell) -> io::Result<()>;

/// Streams frames of a trajectory into a file.
pub struct Trajectory {
    name: &'static str,
    every: u64,
    warmup: bool,
    file: Stream,
    frame: FrameWriter,
    frames: u64,
    /// The step of the last frame written: production's first frame is not
    /// written again when the warm-up's last one was of the same state.
    last_step: Option<u64>,
}

/// What a checkpoint keeps of a trajectory.
#[derive(Serialize, Deserialize)]
struct Written {
    frames: u64,
    bytes: u64,
    #[serde(default)]
    last_step: Option<u64>,
}

impl Trajectory {
    /// Open (or create) the file in the output folder, as it is: it is emptied
    /// when a run starts, or cut back to a checkpoint's length. A failure is
    /// kept for [`Observer::failure`].
    fn open(
        name: &'static str,
        spec: &TrajectorySpec,
        default_file: &str,
        ctx: &ObserverContext,
        frame: FrameWriter,
    ) -> Self {
        let file = match spec.every {
            0 => Stream::refused(
                name,
                format!("observers.{name}.every = 0: must be at least 1"),
            ),
            _ => {
                let file = spec.file.as_deref().unwrap_or(default_file);
                Stream::open(name, file, ctx.output_dir.as_deref())
            }
        };
        Self {
            name,
            every: spec.every.max(1),
            warmup: spec.warmup,
            file,
            frame,
            frames: 0,
            last_step: None,
        }
    }

    fn write(&mut self, s: &Sample<'_>) {
        if self.last_step == Some(s.step) {
            return;
        }
        let frame = self.frame;
        if self
            .file
            .append(|out| frame(out, s, &TiltedCell::of(s.cell)))
        {
            self.frames += 1;
            self.last_step = Some(s.step);
        }
    }
}

impl Observer for Trajectory {
    fn name(&self) -> &str {
        self.name
    }

    fn every(&self) -> u64 {
        self.every
    }

    fn samples_warmup(&self) -> bool {
        self.warmup
    }

    fn needs_pairs(&self) -> bool {
        false
    }

    fn start(&mut self) {
        self.file.settle();
    }

    fn begin(&mut self, s: &Sample<'_>) {
        self.write(s);
    }

    fn observe(&mut self, s: &Sample<'_>) {
        self.write(s);
    }

    fn report(&self, r: &mut Report) {
        r.extra.insert(
            self.name.into(),
            serde_json::json!({
                "file": self.file.path().display().to_string(),
                "frames": self.frames,
                "every": self.every,
                "warmup": self.warmup,
            }),
        );
    }

    fn failure(&self) -> Option<String> {
        self.file.failure()
    }

    fn save(&self) -> Option<serde_json::Value> {
        serde_json::to_value(Written {
            frames: self.frames,
            bytes: self.file.bytes(),
            last_step: self.last_step,
        })
        .ok()
    }

    fn abandon(&mut self) {
        self.file.abandon();
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<(), String> {
        let saved: Written = serde_json::from_value(state).map_err(|e| e.to_string())?;
        self.file.resume_at(saved.bytes)?;
        (self.frames, self.last_step) = (saved.frames, saved.last_step);
        Ok(())
    }
}

/// The columns after the id (and type): position in the tilted cell,
/// velocity, radius, force, and the spin if the spheres have one.
fn atom_columns(
    out: &mut dyn Write,
    s: &Sample<'_>,
    cell: &TiltedCell,
    i: usize,
) -> io::Result<()> {
    let p = s.particles;
    let (r, v, f) = (cell.wrap(p.position[i]), p.velocity[i], p.force[i]);
    write!(
        out,
        "{:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e}",
        r.x, r.y, r.z, v.x, v.y, v.z, p.radius[i], f.x, f.y, f.z
    )?;
    if let Some(w) = p.spin.get(i) {
        write!(out, " {:e} {:e} {:e}", w.x, w.y, w.z)?;
    }
    writeln!(out)
}

/// The header's names of the spin columns (LAMMPS's, or extended XYZ's),
/// or nothing when the spheres have no spins.
fn spin_names(s: &Sample<'_>, names: &'static str) -> &'static str {
    if s.particles.spin.is_empty() {
        ""
    } else {
        names
    }
}

/// Numbers separated by spaces, exact zeros as `0` for the eye.
fn header_numbers(x: &[f64]) -> String {
    let text: Vec<String> = x
        .iter()
        .map(|&x| {
            if x == 0.0 {
                "0".to_string()
            } else {
                format!("{x:e}")
            }
        })
        .collect();
    text.join(" ")
}

/// One frame of a LAMMPS text dump.
fn lammps_frame(out: &mut dyn Write, s: &Sample<'_>, cell: &TiltedCell) -> io::Result<()> {
    let n = s.particles.len();
    write!(
        out,
        "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS xy xz yz pp pp pp\n",
        s.step
    )?;
    for line in cell.lammps_bounds() {
        writeln!(out, "{}", header_numbers(&line))?;
    }
    writeln!(
        out,
        "ITEM: ATOMS id type x y z vx vy vz radius fx fy fz{}",
        spin_names(s, " omegax omegay omegaz")
    )?;
    for i in by_id(s) {
        write!(out, "{} 1 ", s.particles.id[i] + 1)?;
        atom_columns(out, s, cell, i)?;
    }
    Ok(())
}

/// Particle indices in the order of their ids: the engine reorders particles
/// in memory, and frames list them the same way every time (as LAMMPS's
/// `dump_modify sort id`), so a viewer can follow each sphere.
fn by_id(s: &Sample<'_>) -> Vec<usize> {
    let ids = &s.particles.id;
    let mut order = vec![0; ids.len()];
    for (i, &id) in ids.iter().enumerate() {
        order[id as usize] = i;
    }
    order
}

/// One frame of extended XYZ.
fn extxyz_frame(out: &mut dyn Write, s: &Sample<'_>, cell: &TiltedCell) -> io::Result<()> {
    let n = s.particles.len();
    let lattice: Vec<f64> = cell.lattice().iter().flat_map(|v| v.to_array()).collect();
    writeln!(
        out,
        "{n}\nLattice=\"{}\" Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1:force:R:3{} \
         Time={:e} Step={} pbc=\"T T T\"",
        header_numbers(&lattice),
        spin_names(s, ":omega:R:3"),
        s.time,
        s.step
    )?;
    for i in by_id(s) {
        write!(out, "X ")?;
        atom_columns(out, s, cell, i)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use shearcell_core::forces::PairTotals;
    use shearcell_core::particles::Particles;

    /// A 5 x 4 x 3 cell with the given offset, and particles placed all over it.
    fn scene(offset: f64) -> (LeesEdwardsCell, Particles) {
        let mut cell = LeesEdwardsCell::new(DVec3::new(5.0, 4.0, 3.0), 0.7);
        cell.offset = offset;
        let mut p = Particles::uniform(40, 1.0, 1.0);
        for (k, r) in p.position.iter_mut().enumerate() {
            let t = k as f64;
            *r = DVec3::new((1.37 * t) % 5.0, (0.91 * t) % 4.0, (0.53 * t) % 3.0);
        }
        for (k, v) in p.velocity.iter_mut().enumerate() {
            *v = DVec3::new(0.1 * k as f64, -1.0 / 3.0, 2e-7);
        }
        p.force[3] = DVec3::new(-12.5, 1e-20, 0.0);
        (cell, p)
    }

    /// A sample of these particles at `step`.
    fn sample<'a>(
        step: u64,
        cell: &'a LeesEdwardsCell,
        p: &'a Particles,
        pairs: &'a PairTotals,
    ) -> Sample<'a> {
        Sample::of_state((step, 0.75), cell, p, pairs)
    }

    /// The context of the 40 spheres of [`scene`], writing into `output_dir`.
    fn context(cell: &LeesEdwardsCell, output_dir: Option<std::path::PathBuf>) -> ObserverContext {
        ObserverContext {
            particles: 40,
            volume: cell.volume(),
            diameter: 1.0,
            mass: 1.0,
            material_density: 1.0,
            shear_rate: 0.7,
            dt: 1e-3,
            sample_every: 10,
            spins: false,
            output_dir,
        }
    }

    fn frame(cell: &LeesEdwardsCell, p: &Particles, writer: FrameWriter) -> String {
        let pairs = PairTotals::default();
        let s = sample(1200, cell, p, &pairs);
        let mut out = Vec::new();
        writer(&mut out, &s, &TiltedCell::of(cell)).unwrap();
        String::from_utf8(out).unwrap()
    }

    fn numbers(line: &str) -> Vec<f64> {
        line.split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect()
    }

    /// `r` and `q` are the same point of the periodic lattice, to 1e-9.
    fn same_modulo_lattice(r: DVec3, q: DVec3, cell: &TiltedCell) {
        let d = q - r;
        let l = cell.length;
        // d = i a + j b + k c with integers i, j, k.
        let j = d.y / l.y;
        let i = (d.x - j * cell.xy) / l.x;
        let k = d.z / l.z;
        for s in [i, j, k] {
            assert!((s - s.round()).abs() < 1e-9, "{r} -> {q}: {i} {j} {k}");
        }
    }

    #[test]
    fn the_tilt_is_the_offset_folded_into_half_the_cell() {
        for (offset, xy) in [
            (0.0, 0.0),
            (1.3, 1.3),
            (2.49, 2.49),
            (2.5, -2.5),
            (4.2, -0.8),
        ] {
            let (cell, _) = scene(offset);
            let t = TiltedCell::of(&cell);
            assert!((t.xy - xy).abs() < 1e-12, "{offset} -> {}", t.xy);
            // The row above is shifted by the offset: b is a lattice vector of
            // the Lees-Edwards images, (offset, Ly, 0), modulo a.
            let image = DVec3::new(offset, 4.0, 0.0);
            same_modulo_lattice(image, t.lattice()[1], &t);
        }
    }

    #[test]
    fn lammps_header_gives_the_enclosing_box_and_the_tilt() {
        for (offset, bounds) in [
            (1.3, ["0 6.3 1.3", "0 4e0 0", "0 3e0 0"]),
            (4.2, ["-0.8 5 -0.8", "0 4e0 0", "0 3e0 0"]),
        ] {
            let (cell, p) = scene(offset);
            let text = frame(&cell, &p, lammps_frame);
            let lines: Vec<&str> = text.lines().collect();
            assert_eq!(
                lines[..5],
                [
                    "ITEM: TIMESTEP",
                    "1200",
                    "ITEM: NUMBER OF ATOMS",
                    "40",
                    "ITEM: BOX BOUNDS xy xz yz pp pp pp"
                ]
            );
            // Compare numerically: the last digits of 4.2 - 5 are rounding.
            for (line, want) in lines[5..8].iter().zip(bounds) {
                for (a, b) in numbers(line).iter().zip(numbers(want)) {
                    assert!((a - b).abs() < 1e-12, "{line} vs {want}");
                }
            }
            assert_eq!(
                lines[8],
                "ITEM: ATOMS id type x y z vx vy vz radius fx fy fz"
            );
            assert_eq!(lines.len(), 9 + 40);
        }
    }

    #[test]
    fn extxyz_header_has_the_tilted_lattice() {
        let (cell, p) = scene(1.3);
        let text = frame(&cell, &p, extxyz_frame);
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("40"));
        assert_eq!(
            lines.next(),
            Some(
                "Lattice=\"5e0 0 0 1.3e0 4e0 0 0 0 3e0\" \
                 Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1:force:R:3 \
                 Time=7.5e-1 Step=1200 pbc=\"T T T\""
            )
        );
        assert_eq!(lines.count(), 40);
    }

    #[test]
    fn positions_read_back_inside_the_tilted_cell_and_equal_modulo_the_lattice() {
        for offset in [0.0, 1.3, 2.5, 4.2] {
            let (cell, p) = scene(offset);
            let tilted = TiltedCell::of(&cell);
            for (writer, skip, first) in [(lammps_frame as FrameWriter, 9, 2), (extxyz_frame, 2, 1)]
            {
                let text = frame(&cell, &p, writer);
                for (k, line) in text.lines().skip(skip).enumerate() {
                    let cols: Vec<&str> = line.split_whitespace().collect();
                    let x = numbers(&cols[first..].join(" "));
                    let q = DVec3::new(x[0], x[1], x[2]);
                    same_modulo_lattice(p.position[k], q, &tilted);
                    let along_a = (q.x - tilted.xy * q.y / 4.0) / 5.0;
                    assert!((0.0..1.0).contains(&along_a), "{q} outside the tilted cell");
                    // Velocity, radius and force read back to the same bits.
                    assert_eq!(x[3..6], p.velocity[k].to_array());
                    assert_eq!(x[6], 0.5);
                    assert_eq!(x[7..10], p.force[k].to_array());
                }
            }
        }
    }

    #[test]
    fn spins_are_written_after_the_force_when_the_spheres_have_them() {
        let (cell, mut p) = scene(1.3);
        p.spin = (0..p.len())
            .map(|k| DVec3::new(k as f64, -0.5, 1e-3))
            .collect();
        let lammps = frame(&cell, &p, lammps_frame);
        let lines: Vec<&str> = lammps.lines().collect();
        assert_eq!(
            lines[8],
            "ITEM: ATOMS id type x y z vx vy vz radius fx fy fz omegax omegay omegaz"
        );
        let extxyz = frame(&cell, &p, extxyz_frame);
        assert!(extxyz.contains("radius:R:1:force:R:3:omega:R:3 Time="));
        for (text, skip) in [(lammps, 9), (extxyz, 2)] {
            for (k, line) in text.lines().skip(skip).enumerate() {
                let x = numbers(
                    &line
                        .split_whitespace()
                        .skip(2)
                        .collect::<Vec<_>>()
                        .join(" "),
                );
                assert_eq!(x[x.len() - 3..], p.spin[k].to_array(), "{line}");
            }
        }
    }

    #[test]
    fn reading_the_scene_keeps_an_earlier_trajectory_and_a_fresh_run_empties_it() {
        let (cell, p) = scene(1.5);
        let dir = std::env::temp_dir().join(format!("shearcell-dump-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("dump.lammpstrj");
        std::fs::write(&file, "an earlier run's frames\n").unwrap();
        let ctx = context(&cell, Some(dir.clone()));
        let spec = LammpsDumpSpec(TrajectorySpec {
            every: 100,
            file: None,
            warmup: false,
        });
        let mut dump = spec.build(&ctx);
        assert_eq!(dump.failure(), None);
        assert_eq!(
            std::fs::read_to_string(&file).unwrap(),
            "an earlier run's frames\n"
        );
        dump.start();
        assert_eq!(std::fs::metadata(&file).unwrap().len(), 0);
        let pairs = PairTotals::default();
        dump.begin(&sample(0, &cell, &p, &pairs));
        let frame = std::fs::read_to_string(&file).unwrap();
        assert!(frame.starts_with("ITEM: TIMESTEP\n0\n"), "{frame}");
        assert_eq!(dump.save().unwrap()["bytes"], frame.len());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn without_an_output_folder_the_trajectory_fails_before_the_run() {
        let (cell, _) = scene(0.0);
        let ctx = context(&cell, None);
        let spec = LammpsDumpSpec(TrajectorySpec {
            every: 100,
            file: None,
            warmup: false,
        });
        let why = spec.build(&ctx).failure().unwrap();
        assert!(why.contains("no output folder"), "{why}");
        let spec = ExtXyzSpec(TrajectorySpec {
            every: 100,
            file: Some("../elsewhere.xyz".into()),
            warmup: false,
        });
        let why = spec.build(&ctx).failure().unwrap();
        assert!(why.contains("plain file name"), "{why}");
    }
}
