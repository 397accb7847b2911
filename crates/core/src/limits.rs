//! Resource limits, checked before allocating: image sizes, allocation, input file sizes,
//! threads, samples and particles (in the spirit of image-rs's `Limits`).
//!
//! A size read from a file header or typed on the command line is checked here before any
//! buffer is made, so a hostile or mistaken input gives one error naming the value, the limit
//! and the key that raises it, instead of an abort. The defaults are generous for real work;
//! the command line installs the process's limits once ([`install`]) from the environment
//! variable `INLAY_LIMITS` (`INLAY_LIMITS=image-side=65536,alloc=64G`).

use std::fmt;
use std::sync::OnceLock;

use crate::names::NameTable;

/// The kind of an input file, each with its own size limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    /// Settings, cameras, scenes, times files, JSON/TOML/MTL (`text`).
    Text,
    /// Images: EXR, HDR, PFM, PNG, JPEG, TIFF (`image-file`).
    Image,
    /// Meshes: OBJ, PLY, glTF/GLB and their buffers (`mesh-file`).
    Mesh,
}

/// One limit, named by its key in `INLAY_LIMITS`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LimitKey {
    /// Largest width or height of an image, in pixels.
    ImageSide,
    /// Most pixels of one image.
    ImagePixels,
    /// Largest single allocation asked for by an input, in bytes.
    Alloc,
    /// Largest text input, in bytes.
    Text,
    /// Largest image file, in bytes.
    ImageFile,
    /// Largest mesh file, in bytes.
    MeshFile,
    /// Most worker threads.
    Threads,
    /// Most samples per pixel (or per estimate).
    Samples,
    /// Most cloth particles (or mesh vertices from a generator).
    Particles,
}

/// The names of [`LimitKey`], as written in `INLAY_LIMITS`.
pub const LIMIT_KEYS: NameTable<LimitKey> = NameTable::new(
    "limit",
    &[
        ("image-side", LimitKey::ImageSide),
        ("image-pixels", LimitKey::ImagePixels),
        ("alloc", LimitKey::Alloc),
        ("text", LimitKey::Text),
        ("image-file", LimitKey::ImageFile),
        ("mesh-file", LimitKey::MeshFile),
        ("threads", LimitKey::Threads),
        ("samples", LimitKey::Samples),
        ("particles", LimitKey::Particles),
    ],
);

/// The process's resource limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Largest image width or height (default 32768).
    pub image_side: u64,
    /// Most pixels of one image (default 32768², 2³⁰).
    pub image_pixels: u64,
    /// Largest single allocation an input may ask for (default 16 GiB).
    pub alloc: u64,
    /// Largest text file (default 64 MiB).
    pub text: u64,
    /// Largest image file (default 8 GiB).
    pub image_file: u64,
    /// Largest mesh file (default 8 GiB).
    pub mesh_file: u64,
    /// Most worker threads (default 1024; requests above the machine's cores are clamped).
    pub threads: u64,
    /// Most samples per pixel (default 2²⁰).
    pub samples: u64,
    /// Most cloth particles (default 2²⁴).
    pub particles: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            image_side: 32768,
            image_pixels: 1 << 30,
            alloc: 16 << 30,
            text: 64 << 20,
            image_file: 8 << 30,
            mesh_file: 8 << 30,
            threads: 1024,
            samples: 1 << 20,
            particles: 1 << 24,
        }
    }
}

/// A value over its limit; the message names what, the value, the limit and how to raise it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{what} {value} exceeds the limit {limit} (raise it with INLAY_LIMITS={key}=N)")]
pub struct LimitExceeded {
    /// What was measured ("image width", "samples per pixel", …).
    pub what: String,
    /// The value asked for.
    pub value: u64,
    /// The limit.
    pub limit: u64,
    /// The key that raises the limit.
    pub key: &'static str,
}

/// A malformed `INLAY_LIMITS` entry.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LimitParseError {
    /// An entry without `=`.
    #[error("limit {0:?} is not KEY=VALUE")]
    Syntax(String),
    /// An unknown key.
    #[error(transparent)]
    Key(#[from] crate::names::UnknownName),
    /// A value that is not a positive whole number (with an optional K, M, G or T suffix).
    #[error("limit {key}={value:?}: not a positive number (suffixes K, M, G, T allowed)")]
    Value {
        /// The key.
        key: String,
        /// The value as written.
        value: String,
    },
}

impl Limits {
    fn slot(&mut self, key: LimitKey) -> &mut u64 {
        match key {
            LimitKey::ImageSide => &mut self.image_side,
            LimitKey::ImagePixels => &mut self.image_pixels,
            LimitKey::Alloc => &mut self.alloc,
            LimitKey::Text => &mut self.text,
            LimitKey::ImageFile => &mut self.image_file,
            LimitKey::MeshFile => &mut self.mesh_file,
            LimitKey::Threads => &mut self.threads,
            LimitKey::Samples => &mut self.samples,
            LimitKey::Particles => &mut self.particles,
        }
    }

    /// The value of one limit.
    pub fn get(&self, key: LimitKey) -> u64 {
        let mut copy = *self;
        *copy.slot(key)
    }

    /// These limits with `spec` applied: comma-separated `KEY=VALUE` entries, values whole
    /// numbers with an optional binary suffix (`K` = 2¹⁰ … `T` = 2⁴⁰) or an exponent (`4e9`).
    pub fn with_spec(mut self, spec: &str) -> Result<Self, LimitParseError> {
        for entry in spec.split(',').map(str::trim).filter(|e| !e.is_empty()) {
            let (k, v) = entry.split_once('=').ok_or_else(|| LimitParseError::Syntax(entry.to_string()))?;
            let key = LIMIT_KEYS.lookup(k.trim())?;
            let value = parse_amount(v.trim())
                .ok_or_else(|| LimitParseError::Value { key: k.trim().to_string(), value: v.to_string() })?;
            *self.slot(key) = value;
        }
        Ok(self)
    }

    fn check(&self, key: LimitKey, what: impl fmt::Display, value: u64) -> Result<(), LimitExceeded> {
        let limit = self.get(key);
        if value > limit {
            return Err(LimitExceeded { what: what.to_string(), value, limit, key: LIMIT_KEYS.name_of(key) });
        }
        Ok(())
    }

    /// Checks an image of `width`×`height` with `bytes_per_pixel` bytes a pixel: each side,
    /// the pixel count and the allocation.
    pub fn check_image(&self, width: u64, height: u64, bytes_per_pixel: u64) -> Result<(), LimitExceeded> {
        self.check(LimitKey::ImageSide, "image width", width)?;
        self.check(LimitKey::ImageSide, "image height", height)?;
        let pixels = width.saturating_mul(height);
        self.check(LimitKey::ImagePixels, format!("image of {width}x{height}: pixel count"), pixels)?;
        self.check_alloc(format!("image of {width}x{height}: bytes"), pixels.saturating_mul(bytes_per_pixel))
    }

    /// Checks one allocation of `bytes`.
    pub fn check_alloc(&self, what: impl fmt::Display, bytes: u64) -> Result<(), LimitExceeded> {
        self.check(LimitKey::Alloc, what, bytes)
    }

    /// Checks an input file's size.
    pub fn check_file(&self, kind: FileKind, bytes: u64) -> Result<(), LimitExceeded> {
        let key = self.file_key(kind);
        self.check(key, "file size in bytes", bytes)
    }

    /// The largest file of `kind`.
    pub fn file_limit(&self, kind: FileKind) -> u64 {
        self.get(self.file_key(kind))
    }

    fn file_key(&self, kind: FileKind) -> LimitKey {
        match kind {
            FileKind::Text => LimitKey::Text,
            FileKind::Image => LimitKey::ImageFile,
            FileKind::Mesh => LimitKey::MeshFile,
        }
    }

    /// Checks a sample count.
    pub fn check_samples(&self, what: impl fmt::Display, n: u64) -> Result<(), LimitExceeded> {
        self.check(LimitKey::Samples, what, n)
    }

    /// Checks a particle count.
    pub fn check_particles(&self, n: u64) -> Result<(), LimitExceeded> {
        self.check(LimitKey::Particles, "cloth particles", n)
    }

    /// Checks a thread count against the limit, then clamps it to the machine's cores; the
    /// note says when it was clamped.
    pub fn threads(&self, requested: u64) -> Result<(usize, Option<String>), LimitExceeded> {
        self.check(LimitKey::Threads, "--threads", requested)?;
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
        if requested > cores {
            let note =
                format!("--threads {requested} is more than this machine's {cores} cores; using {cores}");
            return Ok((cores as usize, Some(note)));
        }
        Ok((requested as usize, None))
    }
}

fn parse_amount(v: &str) -> Option<u64> {
    let (digits, shift) = match v.chars().last()?.to_ascii_uppercase() {
        'K' => (&v[..v.len() - 1], 10),
        'M' => (&v[..v.len() - 1], 20),
        'G' => (&v[..v.len() - 1], 30),
        'T' => (&v[..v.len() - 1], 40),
        _ => (v, 0),
    };
    let n: f64 = digits.parse().ok()?;
    let n = n * (1u64 << shift) as f64;
    (n.is_finite() && n >= 1.0 && n <= u64::MAX as f64 && n.fract() == 0.0).then_some(n as u64)
}

static INSTALLED: OnceLock<Limits> = OnceLock::new();

/// Makes `limits` the process's limits; the first call wins. Returns false when limits were
/// already installed (or read) with other values.
pub fn install(limits: Limits) -> bool {
    *INSTALLED.get_or_init(|| limits) == limits
}

/// The process's limits: those installed, or the defaults.
pub fn current() -> Limits {
    *INSTALLED.get_or_init(Limits::default)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_sets_keys_and_refuses_nonsense() {
        let l = Limits::default().with_spec("image-side=65536, alloc=64G,samples=4e6").unwrap();
        assert_eq!(l.image_side, 65536);
        assert_eq!(l.alloc, 64 << 30);
        assert_eq!(l.samples, 4_000_000);
        assert_eq!(l.text, Limits::default().text);
        let e = Limits::default().with_spec("pixles=3").unwrap_err().to_string();
        assert!(e.contains("image-pixels"), "lists the valid keys: {e}");
        for bad in ["alloc=-1", "alloc=0", "alloc=1.5", "alloc=nan", "alloc=", "alloc"] {
            assert!(Limits::default().with_spec(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn image_checks_name_value_limit_and_key() {
        let l = Limits::default();
        assert!(l.check_image(32768, 32768, 4).is_ok());
        let e = l.check_image(200000, 100000, 12).unwrap_err();
        assert_eq!((e.value, e.limit, e.key), (200000, 32768, "image-side"));
        assert!(e.to_string().contains("INLAY_LIMITS=image-side=N"), "{e}");
        let e = l.check_image(32768, 32768, 32).unwrap_err();
        assert_eq!(e.key, "alloc");
        let e = l.check_image(u64::MAX, u64::MAX, u64::MAX).unwrap_err();
        assert_eq!(e.key, "image-side");
        let small = Limits { image_side: u64::MAX, ..l };
        assert_eq!(small.check_image(u64::MAX, u64::MAX, 1).unwrap_err().key, "image-pixels");
    }

    #[test]
    fn threads_are_clamped_to_the_machine() {
        let l = Limits::default();
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        assert_eq!(l.threads(1).unwrap(), (1, None));
        let (n, note) = l.threads(1000).unwrap();
        assert_eq!(n, cores.min(1000));
        assert_eq!(note.is_some(), cores < 1000);
        assert_eq!(l.threads(100_000).unwrap_err().key, "threads");
    }
}
