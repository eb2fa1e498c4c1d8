//! A file in the run's output folder that an observer appends to as the run
//! goes (a trajectory's frames, the thermo log's lines), each piece flushed
//! as it is written, so that `tail -f` follows the run and a killed run
//! leaves whole pieces.
//!
//! Neither opening the file nor restoring a checkpoint changes it, so that a
//! refused run or resume leaves it as it was: the observer [`settle`]s it
//! when the run goes ([`Observer::start`]): a fresh run's is emptied, a
//! resumed run's cut back to its length at the checkpoint
//! ([`resume_at`](Stream::resume_at)). A write error keeps the first message
//! for [`Observer::failure`], cuts off the piece it broke and stops the
//! stream.
//!
//! [`settle`]: Stream::settle
//! [`Observer::start`]: shearcell_core::observer::Observer::start
//! [`Observer::failure`]: shearcell_core::observer::Observer::failure

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// A file appended to piece by piece.
pub struct Stream {
    /// The observer writing it (for messages).
    observer: &'static str,
    path: PathBuf,
    out: Option<BufWriter<File>>,
    /// The file's length after the last whole piece.
    bytes: u64,
    /// Whether opening made the file (it was not there before).
    made: bool,
    error: Option<String>,
}

impl Stream {
    /// Open (or create) `file` in the output folder `dir`, as it is. A
    /// failure (no folder, a name with folders in it, the file cannot be
    /// made) is kept for [`failure`](Self::failure).
    pub fn open(observer: &'static str, file: &str, dir: Option<&Path>) -> Self {
        let path = dir.unwrap_or(Path::new("")).join(file);
        let there = path.exists();
        let opened = Self::create(observer, file, dir);
        let made = opened.is_ok() && !there;
        let (out, error) = match opened {
            Ok(out) => (Some(out), None),
            Err(e) => (None, Some(e)),
        };
        Self {
            observer,
            path,
            out,
            bytes: 0,
            made,
            error,
        }
    }

    /// A stream that never opened: the observer's settings are refused
    /// (`why`, for [`failure`](Self::failure)).
    pub fn refused(observer: &'static str, why: String) -> Self {
        Self {
            observer,
            path: PathBuf::new(),
            out: None,
            bytes: 0,
            made: false,
            error: Some(why),
        }
    }

    fn create(observer: &str, file: &str, dir: Option<&Path>) -> Result<BufWriter<File>, String> {
        if Path::new(file).file_name() != Some(file.as_ref()) {
            return Err(format!(
                "observers.{observer}.file = {file:?}: must be a plain file name (it is written into the run's output folder)"
            ));
        }
        let dir = dir.ok_or_else(|| {
            format!("observer `{observer}` writes a file, but this run has no output folder")
        })?;
        let path = dir.join(file);
        std::fs::create_dir_all(dir)
            .and_then(|()| {
                OpenOptions::new()
                    .create(true)
                    .write(true)
                    .truncate(false)
                    .open(&path)
            })
            .map(BufWriter::new)
            .map_err(|e| format!("observer `{observer}`: creating {}: {e}", path.display()))
    }

    /// Where the file is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file's length after the last whole piece written.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// The first trouble with the file, if any.
    pub fn failure(&self) -> Option<String> {
        self.error.clone()
    }

    /// The message of a trouble with the file.
    fn trouble(&self, doing: &str, e: impl std::fmt::Display) -> String {
        format!(
            "observer `{}`: {doing} {}: {e}",
            self.observer,
            self.path.display()
        )
    }

    /// Take the file as holding `bytes` of ours, a checkpoint's length (it
    /// is cut back to it by [`settle`](Self::settle)); refused if it holds
    /// fewer.
    pub fn resume_at(&mut self, bytes: u64) -> Result<(), String> {
        let held = self.held()?;
        if held < bytes {
            return Err(self.trouble(
                "resuming",
                format!(
                    "it holds {held} bytes, fewer than the {bytes} it held at the checkpoint: it \
                     was changed since, or the run resumes into another folder (copy the file \
                     there, or resume without --out)"
                ),
            ));
        }
        self.bytes = bytes;
        Ok(())
    }

    /// Cut the file to what has been written into it (nothing, before a
    /// fresh run; a checkpoint's length, for a resumed one) and write on
    /// from there. A failure is kept for [`failure`](Self::failure).
    pub fn settle(&mut self) {
        let doing = if self.bytes == 0 {
            "emptying"
        } else {
            "cutting back"
        };
        let Some(out) = self.out.as_mut() else { return };
        let bytes = self.bytes;
        let cut = out.flush().and_then(|()| {
            let file = out.get_mut();
            file.set_len(bytes)?;
            file.seek(SeekFrom::Start(bytes)).map(|_| ())
        });
        if let Err(e) = cut {
            let why = self.trouble(doing, e);
            self.fail(why);
        }
    }

    /// Empty the file and write `contents` as its first piece (a log whose
    /// lines so far are all in memory).
    pub fn rewrite(&mut self, contents: &[u8]) {
        self.bytes = 0;
        self.settle();
        self.append(|out| out.write_all(contents));
    }

    /// The file's length on disk now.
    fn held(&self) -> Result<u64, String> {
        let Some(out) = self.out.as_ref() else {
            return Err(self.failure().unwrap_or_default());
        };
        let held = out.get_ref().metadata().map(|m| m.len());
        held.map_err(|e| self.trouble("reading", e))
    }

    /// Write one piece and flush it; false (and the stream stopped) if that
    /// failed, or if the stream had stopped before.
    pub fn append(&mut self, piece: impl FnOnce(&mut dyn Write) -> io::Result<()>) -> bool {
        let Some(out) = self.out.as_mut() else {
            return false;
        };
        let written = piece(out)
            .and_then(|()| out.flush())
            .and_then(|()| out.get_mut().stream_position());
        match written {
            Ok(end) => {
                self.bytes = end;
                true
            }
            Err(e) => {
                let why = self.trouble("writing", e);
                self.fail(why);
                false
            }
        }
    }

    /// Keep the first error, and stop writing: what is still buffered is
    /// dropped, and the file cut back (if it can be) to its last whole piece.
    fn fail(&mut self, why: String) {
        self.error.get_or_insert(why);
        if let Some(out) = self.out.take() {
            let (file, _unwritten) = out.into_parts();
            let _ = file.set_len(self.bytes);
        }
    }

    /// The run the file was opened for was refused: remove the file if
    /// opening made it, and stop.
    pub fn abandon(&mut self) {
        if self.made {
            self.out = None;
            let _ = std::fs::remove_file(&self.path);
            self.error = Some(self.trouble("removed", "the run it was made for was refused"));
        }
    }
}
