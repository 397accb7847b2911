//! Renders that survive a kill: the finished units of a render (tiles, adaptive rows; see
//! [`inlay_render::checkpoint`]) saved as they go into a checkpoint folder, and taken back by
//! the same command run again, so that its result is the uninterrupted run's bit for bit.
//!
//! A folder holds `header.json` (the fingerprint's hash and the settings it summarises) and
//! batch files `batch_NNNNNN.bin`, each written whole (temporary file, fsync, rename) by a
//! background thread every [`FLUSH_INTERVAL`] or so, each ending in a checksum: a process
//! killed at any instant leaves only whole batches. A checkpoint whose fingerprint differs
//! (another scene, spp, seed, size, frame, region, adaptive settings or program version) is
//! not mixed in: it is said in one line and replaced.
//!
//! Batch format (little-endian): `INLAYCKP`, u32 format, u64 fingerprint, u32 records; per
//! record a u8 kind (0 tile: u32 x0 y0 x1 y1, u32 width height spp, u8 layers, the layers'
//! passes as f32 — beauty xyz, alpha, mask, depth, normal xyz, albedo xyz per pixel; 1 adaptive
//! row: u8 pass, u32 y, u32 pixels (the row's in pass 1, those the pass sampled after it), per
//! pixel 24 f32 sums, u32 samples, 5 f64 sums); then
//! the FNV-1a 64 hash of everything before it.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use glam::Vec3;
use inlay_render::{Checkpoint, Passes, PixelState, Region, UnitData, WorkUnit};

use crate::{Context, Result};

/// How often the background writer saves the units finished since its last save.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(2);
const MAGIC: &[u8; 8] = b"INLAYCKP";
const FORMAT: u32 = 3;

/// Where a command keeps its checkpoint.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Checkpointing {
    /// Beside the output: `OUT.checkpoint/` (the default).
    #[default]
    Beside,
    /// In this folder: `DIR/<output name>.checkpoint/`.
    In(PathBuf),
    /// Not at all.
    Off,
}

impl Checkpointing {
    /// The checkpoint folder of output `out` (None when off): `<folder>/<out name><suffix>.checkpoint`.
    pub fn folder(&self, out: &Path, suffix: &str) -> Option<PathBuf> {
        let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        let mut name = format!("{name}{suffix}.checkpoint");
        // A name the file system would refuse (most allow 255 bytes): its start and a hash.
        if name.len() > MAX_FOLDER_NAME {
            let mut bytes = 0;
            let start: String = name
                .chars()
                .take_while(|c| {
                    bytes += c.len_utf8();
                    bytes <= MAX_FOLDER_NAME / 2
                })
                .collect();
            name = format!("{start}-{:016x}.checkpoint", fnv(FNV_START, name.as_bytes()));
        }
        match self {
            Self::Beside => Some(out.with_file_name(name)),
            Self::In(dir) => Some(dir.join(name)),
            Self::Off => None,
        }
    }
}

/// Longest checkpoint folder name written as it is (bytes).
const MAX_FOLDER_NAME: usize = 200;

/// FNV-1a 64 over `bytes`, continuing from `h`.
fn fnv(h: u64, bytes: &[u8]) -> u64 {
    bytes.iter().fold(h, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}
const FNV_START: u64 = 0xcbf2_9ce4_8422_2325;

/// What a checkpoint was made from: a hash over the inputs, and the settings by name (what
/// the mismatch line names).
#[derive(Clone, Debug)]
pub struct Fingerprint {
    hash: u64,
    settings: BTreeMap<String, String>,
    /// The hashed inputs' names, in order.
    inputs: Vec<String>,
}

impl Fingerprint {
    /// A fingerprint of work `kind` (e.g. `render`, `insert layers`) by this program version.
    pub fn new(kind: &str) -> Self {
        let mut f = Self { hash: FNV_START, settings: BTreeMap::new(), inputs: Vec::new() };
        f.setting("work", kind);
        f.setting("version", env!("CARGO_PKG_VERSION"));
        f
    }

    /// A named setting (hashed, and named when it differs).
    pub fn setting(&mut self, name: &str, value: impl std::fmt::Display) -> &mut Self {
        let v = value.to_string();
        self.hash = fnv(fnv(fnv(self.hash, name.as_bytes()), b"="), v.as_bytes());
        self.settings.insert(name.to_string(), v);
        self
    }

    /// Input bytes, hashed (a change is named `label changed` when no setting differs).
    pub fn bytes(&mut self, label: &str, bytes: &[u8]) -> &mut Self {
        let h = fnv(FNV_START, bytes);
        self.inputs.push(format!("{HASHED}{label}"));
        self.setting(&format!("{HASHED}{label}"), format!("{h:016x}"))
    }

    /// The files a scene refers to: every string of `value` (the loaded scene file, its paths
    /// resolved) that names an existing file, by size, modification time and the hash of its
    /// first and last 64 KiB (a cheap stand-in for hashing large meshes and maps whole).
    pub fn referenced_files(&mut self, value: &serde_json::Value) -> &mut Self {
        let mut paths = Vec::new();
        collect_strings(value, &mut paths);
        paths.sort();
        paths.dedup();
        let mut h = FNV_START;
        for p in paths.iter().map(Path::new).filter(|p| p.is_file()) {
            h = fnv(h, p.to_string_lossy().as_bytes());
            h = fnv(h, &file_stamp(p).to_le_bytes());
        }
        self.inputs.push(format!("{HASHED}the files it refers to"));
        self.setting(&format!("{HASHED}the files it refers to"), format!("{h:016x}"))
    }

    /// The hash.
    pub fn hash(&self) -> u64 {
        self.hash
    }

    /// What differs from `old`'s settings, `name old → new`, comma-separated.
    fn differences(&self, old: &BTreeMap<String, String>) -> String {
        let mut names: Vec<&String> = self.settings.keys().chain(old.keys()).collect();
        names.sort();
        names.dedup();
        let changed: Vec<&String> =
            names.into_iter().filter(|n| old.get(*n) != self.settings.get(*n)).collect();
        let shown: Vec<String> = changed
            .iter()
            .filter(|n| !n.starts_with(HASHED))
            .map(|n| {
                let v = |m: &BTreeMap<String, String>| m.get(*n).map_or("none".to_string(), |s| short(s));
                format!("{n} {} → {}", v(old), v(&self.settings))
            })
            .collect();
        // Of the hashed inputs the first that changed, in the order they were given (the
        // scene file before the scene it loads to).
        let hashed = self.inputs.iter().find(|n| changed.contains(n)).and_then(|n| n.strip_prefix(HASHED));
        match (shown.is_empty(), hashed) {
            (false, _) => shown.join(", "),
            (true, Some(h)) => format!("{h} changed"),
            (true, None) => "its inputs differ".into(),
        }
    }
}

/// A batch's checksum: FNV-1a's step over 64-bit words (eight times FNV's speed on the
/// megabytes a batch holds), the tail bytewise.
fn checksum(bytes: &[u8]) -> u64 {
    let mut words = bytes.chunks_exact(8);
    let mut h = FNV_START;
    for w in &mut words {
        let v = u64::from_le_bytes([w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]]);
        h = (h ^ v).wrapping_mul(0x100_0000_01b3).rotate_left(29);
    }
    fnv(h, words.remainder())
}

/// Names of hashed inputs start with this (they are named, not shown, when they differ).
const HASHED: &str = "#";

/// A setting's value as shown: long ones cut.
fn short(s: &str) -> String {
    if s.chars().count() > 40 {
        format!("{}…", s.chars().take(39).collect::<String>())
    } else {
        s.to_string()
    }
}

fn collect_strings(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::String(s) if !s.is_empty() && s.len() < 4096 => out.push(s.clone()),
        serde_json::Value::Array(a) => a.iter().for_each(|v| collect_strings(v, out)),
        serde_json::Value::Object(m) => m.values().for_each(|v| collect_strings(v, out)),
        _ => {}
    }
}

/// A file's size, modification time and the hash of its first and last 64 KiB.
fn file_stamp(p: &Path) -> u64 {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(meta) = std::fs::metadata(p) else { return 0 };
    let mut h = fnv(FNV_START, &meta.len().to_le_bytes());
    if let Ok(t) = meta.modified().map(|t| t.duration_since(std::time::UNIX_EPOCH).unwrap_or_default()) {
        h = fnv(h, &t.as_nanos().to_le_bytes());
    }
    const PART: u64 = 64 * 1024;
    if let Ok(mut f) = std::fs::File::open(p) {
        let mut buf = Vec::with_capacity(PART as usize);
        let _ = Read::by_ref(&mut f).take(PART).read_to_end(&mut buf);
        if meta.len() > 2 * PART && f.seek(SeekFrom::End(-(PART as i64))).is_ok() {
            let _ = f.take(PART).read_to_end(&mut buf);
        }
        h = fnv(h, &buf);
    }
    h
}

/// What a run saved into its checkpoint.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Saved {
    /// Units saved.
    pub units: usize,
    /// Batch files written.
    pub batches: usize,
    /// Bytes written.
    pub bytes: u64,
    /// CPU seconds the writer thread spent (Linux; 0 elsewhere).
    pub writer_cpu_s: f64,
}

/// CPU seconds of the calling thread so far (Linux `/proc/thread-self/schedstat`; 0 elsewhere).
fn thread_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|t| t.split_whitespace().next()?.parse::<u64>().ok())
        .map_or(0.0, |ns| ns as f64 * 1e-9)
}

/// What opening a checkpoint found.
#[derive(Clone, Debug, PartialEq)]
pub enum Opened {
    /// None there: a fresh start.
    Fresh,
    /// This many units kept from an earlier run.
    Resumed(usize),
    /// One made with other settings (the line says which), replaced by a fresh one.
    Replaced(String),
}

/// A checkpoint folder open for a render: the kept units (given back once each) and a
/// background writer saving newly finished ones.
pub struct Store {
    dir: PathBuf,
    hash: u64,
    kept: Mutex<HashMap<WorkUnit, UnitData>>,
    /// The units finished since the writer's last batch, and whether to stop.
    shared: Arc<Shared>,
    writer: Mutex<Option<std::thread::JoinHandle<std::result::Result<Saved, String>>>>,
}

/// What the render threads hand the writer: finished units are pushed (no wake-up: the writer
/// looks every [`FLUSH_INTERVAL`]), the end is signalled.
#[derive(Default)]
struct Shared {
    state: Mutex<Pending>,
    wake: Condvar,
}

#[derive(Default)]
struct Pending {
    units: Vec<(WorkUnit, UnitData)>,
    /// None while the render runs; then whether to save what is pending.
    stop: Option<bool>,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct Header {
    format: u32,
    hash: String,
    settings: BTreeMap<String, String>,
}

impl Store {
    /// Opens (or starts) the checkpoint in `dir` for work fingerprinted `fp`; units kept by a
    /// run with another fingerprint are removed. Says what it found.
    pub fn open(dir: &Path, fp: &Fingerprint) -> Result<(Self, Opened)> {
        let mut opened = Opened::Fresh;
        let mut kept = HashMap::new();
        let mut next = 1u32;
        let header_path = dir.join("header.json");
        if header_path.is_file() {
            let old: Option<Header> =
                std::fs::read(&header_path).ok().and_then(|b| serde_json::from_slice(&b).ok());
            match old {
                Some(h) if h.format == FORMAT && h.hash == format!("{:016x}", fp.hash) => {
                    for (n, path) in batches(dir) {
                        next = next.max(n + 1);
                        // A batch that fails its checksum (a disk error) is skipped: its units
                        // are rendered again.
                        if let Some(units) = std::fs::read(&path).ok().and_then(|b| decode_batch(&b, fp.hash))
                        {
                            kept.extend(units);
                        }
                    }
                    opened = Opened::Resumed(kept.len());
                }
                Some(h) => opened = Opened::Replaced(fp.differences(&h.settings)),
                None => opened = Opened::Replaced("its header cannot be read".into()),
            }
            if matches!(opened, Opened::Replaced(_)) {
                clear(dir).with_context(|| format!("clearing the checkpoint {}", dir.display()))?;
            }
        }
        let header =
            Header { format: FORMAT, hash: format!("{:016x}", fp.hash), settings: fp.settings.clone() };
        inlay_io::write_atomic(&header_path, |w| {
            serde_json::to_writer_pretty(&mut *w, &header)
                .map_err(|e| inlay_io::IoError::invalid(&header_path, e.to_string()))
        })?;
        let (wdir, hash) = (dir.to_path_buf(), fp.hash);
        let shared = Arc::new(Shared::default());
        let theirs = shared.clone();
        let writer = std::thread::Builder::new()
            .name("checkpoint writer".into())
            .spawn(move || write_loop(&wdir, hash, next, &theirs))
            .map_err(|e| crate::Error::Invalid(format!("cannot start the checkpoint writer: {e}")))?;
        let store = Self {
            dir: dir.to_path_buf(),
            hash: fp.hash,
            kept: Mutex::new(kept),
            shared,
            writer: Mutex::new(Some(writer)),
        };
        Ok((store, opened))
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Stops the writer once it has saved what is pending (`keep_pending`: a cancelled or
    /// failed render) or without saving it (a finished render, whose output is written next:
    /// the last seconds of work are not worth an fsync the run would wait for); returns what
    /// this run saved.
    pub fn finish(&self, keep_pending: bool) -> Result<Saved> {
        {
            let mut st = self.shared.state.lock().unwrap_or_else(|e| e.into_inner());
            st.stop.get_or_insert(keep_pending);
        }
        self.shared.wake.notify_all();
        let handle = self.writer.lock().unwrap_or_else(|e| e.into_inner()).take();
        match handle.map(|h| h.join()) {
            Some(Ok(Ok(n))) => Ok(n),
            Some(Ok(Err(e))) => Err(crate::Error::Invalid(format!("checkpoint {}: {e}", self.dir.display()))),
            Some(Err(_)) => {
                Err(crate::Error::Invalid(format!("checkpoint {}: its writer failed", self.dir.display())))
            }
            None => Ok(Saved::default()),
        }
    }

    /// The hash the batches carry.
    pub fn hash(&self) -> u64 {
        self.hash
    }
}

impl Drop for Store {
    fn drop(&mut self) {
        let _ = self.finish(true);
    }
}

impl Checkpoint for Store {
    fn restore(&self, unit: &WorkUnit) -> Option<UnitData> {
        self.kept.lock().unwrap_or_else(|e| e.into_inner()).remove(unit)
    }

    fn finished(&self, unit: &WorkUnit, data: UnitData) {
        self.shared.state.lock().unwrap_or_else(|e| e.into_inner()).units.push((*unit, data));
    }
}

/// Removes a checkpoint folder (its output is written).
pub fn remove(dir: &Path) -> Result<()> {
    match std::fs::remove_dir_all(dir) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(crate::Error::Invalid(format!("removing the checkpoint {}: {e}", dir.display()))),
    }
}

/// The checkpoint's own files in `dir` (the header, batches, their temporaries).
fn clear(dir: &Path) -> std::io::Result<()> {
    for e in std::fs::read_dir(dir)?.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let ours = name == "header.json" || name.starts_with("batch_") || name.starts_with(".batch_");
        if ours && e.path().is_file() {
            std::fs::remove_file(e.path())?;
        }
    }
    Ok(())
}

/// The batch files of `dir`, by number.
fn batches(dir: &Path) -> Vec<(u32, PathBuf)> {
    let mut v: Vec<(u32, PathBuf)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let n = name.strip_prefix("batch_")?.strip_suffix(".bin")?.parse().ok()?;
            Some((n, e.path()))
        })
        .collect();
    v.sort();
    v
}

/// The writer thread: every [`FLUSH_INTERVAL`] it takes the units finished meanwhile and
/// saves them as one batch; at the end it saves the rest or drops it, as told.
fn write_loop(dir: &Path, hash: u64, mut next: u32, shared: &Shared) -> std::result::Result<Saved, String> {
    let cpu0 = thread_cpu_s();
    let mut saved = Saved::default();
    let mut first_error = None;
    loop {
        let (units, stop) = {
            let st = shared.state.lock().unwrap_or_else(|e| e.into_inner());
            let (mut st, _) = shared
                .wake
                .wait_timeout_while(st, FLUSH_INTERVAL, |st| st.stop.is_none())
                .unwrap_or_else(|e| e.into_inner());
            (std::mem::take(&mut st.units), st.stop)
        };
        if !units.is_empty() && stop != Some(false) {
            let path = dir.join(format!("batch_{next:06}.bin"));
            match write_batch(&path, hash, &units) {
                Ok(bytes) => {
                    saved.units += units.len();
                    saved.batches += 1;
                    saved.bytes += bytes;
                    next += 1;
                }
                Err(e) => {
                    first_error.get_or_insert(e.to_string());
                }
            }
        }
        if stop.is_some() {
            saved.writer_cpu_s = thread_cpu_s() - cpu0;
            return match first_error {
                Some(e) => Err(e),
                None => Ok(saved),
            };
        }
    }
}

/// Writes one batch whole; returns its size.
fn write_batch(
    path: &Path,
    hash: u64,
    units: &[(WorkUnit, UnitData)],
) -> std::result::Result<u64, inlay_io::IoError> {
    let mut bytes = Vec::new();
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT.to_le_bytes());
    bytes.extend_from_slice(&hash.to_le_bytes());
    bytes.extend_from_slice(&(units.len() as u32).to_le_bytes());
    for (unit, data) in units {
        encode_unit(&mut bytes, unit, data);
    }
    let sum = checksum(&bytes);
    bytes.extend_from_slice(&sum.to_le_bytes());
    inlay_io::write_atomic(path, |w| w.write_all(&bytes).map_err(|e| inlay_io::IoError::new(path, e)))?;
    Ok(bytes.len() as u64)
}

fn put_u32(b: &mut Vec<u8>, v: usize) {
    b.extend_from_slice(&(v as u32).to_le_bytes());
}

fn put_f32s(b: &mut Vec<u8>, v: impl IntoIterator<Item = f32>) {
    for x in v {
        b.extend_from_slice(&x.to_le_bytes());
    }
}

fn put_passes(b: &mut Vec<u8>, p: &Passes) {
    for i in 0..p.width * p.height {
        let v3 = |v: Vec3| v.to_array();
        put_f32s(b, v3(p.beauty[i]));
        put_f32s(b, [p.alpha[i], p.mask[i], p.depth[i]]);
        put_f32s(b, v3(p.normal[i]));
        put_f32s(b, v3(p.albedo[i]));
    }
}

/// One record: the unit and its data.
fn encode_unit(b: &mut Vec<u8>, unit: &WorkUnit, data: &UnitData) {
    match (unit, data) {
        (WorkUnit::Tile(r), UnitData::Tile { full, local }) => {
            b.reserve(30 + (1 + local.is_some() as usize) * full.width * full.height * 48);
            b.push(0);
            for v in [r.x0, r.y0, r.x1, r.y1, full.width, full.height, full.spp as usize] {
                put_u32(b, v);
            }
            b.push(1 + local.is_some() as u8);
            put_passes(b, full);
            if let Some(l) = local {
                put_passes(b, l);
            }
        }
        (WorkUnit::AdaptiveRow { pass, y }, UnitData::Row(px)) => {
            b.reserve(10 + px.len() * (24 * 4 + 4 + 5 * 8));
            b.push(1);
            b.push(*pass);
            put_u32(b, *y);
            put_u32(b, px.len());
            for s in px {
                put_f32s(b, s.full.iter().chain(&s.local).copied());
                put_u32(b, s.n as usize);
                for m in s.moments {
                    b.extend_from_slice(&m.to_le_bytes());
                }
            }
        }
        // A unit is never given another unit's data; such a record is not written.
        _ => {}
    }
}

/// Reads little-endian numbers off a byte slice.
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        if self.0.len() < n {
            return None;
        }
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        Some(a)
    }
    fn u8(&mut self) -> Option<u8> {
        self.take(1).map(|b| b[0])
    }
    fn u32(&mut self) -> Option<u32> {
        self.take(4).map(|b| u32::from_le_bytes(b.try_into().unwrap_or_default()))
    }
    fn u64(&mut self) -> Option<u64> {
        self.take(8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or_default()))
    }
    fn f32(&mut self) -> Option<f32> {
        self.u32().map(f32::from_bits)
    }
    fn f64(&mut self) -> Option<f64> {
        self.u64().map(f64::from_bits)
    }
    fn vec3(&mut self) -> Option<Vec3> {
        Some(Vec3::new(self.f32()?, self.f32()?, self.f32()?))
    }
}

fn read_passes(r: &mut Reader, w: usize, h: usize, spp: u32) -> Option<Passes> {
    // 12 floats a pixel: refuse sizes the record cannot hold before allocating.
    if w.checked_mul(h)?.checked_mul(48)? > r.0.len() {
        return None;
    }
    let mut p = Passes::new(w, h, spp);
    for i in 0..w * h {
        p.beauty[i] = r.vec3()?;
        p.alpha[i] = r.f32()?;
        p.mask[i] = r.f32()?;
        p.depth[i] = r.f32()?;
        p.normal[i] = r.vec3()?;
        p.albedo[i] = r.vec3()?;
    }
    Some(p)
}

fn decode_unit(r: &mut Reader) -> Option<(WorkUnit, UnitData)> {
    match r.u8()? {
        0 => {
            let mut v = [0usize; 7];
            for x in &mut v {
                *x = r.u32()? as usize;
            }
            let [x0, y0, x1, y1, w, h, spp] = v;
            let layers = r.u8()?;
            let full = read_passes(r, w, h, spp as u32)?;
            let local = if layers == 2 { Some(read_passes(r, w, h, spp as u32)?) } else { None };
            Some((WorkUnit::Tile(Region { x0, y0, x1, y1 }), UnitData::Tile { full, local }))
        }
        1 => {
            let pass = r.u8()?;
            let y = r.u32()? as usize;
            let n = r.u32()? as usize;
            if n.checked_mul(24 * 4 + 4 + 5 * 8)? > r.0.len() {
                return None;
            }
            let mut px = Vec::with_capacity(n);
            for _ in 0..n {
                let mut s = PixelState::default();
                for v in s.full.iter_mut().chain(s.local.iter_mut()) {
                    *v = r.f32()?;
                }
                s.n = r.u32()?;
                for m in &mut s.moments {
                    *m = r.f64()?;
                }
                px.push(s);
            }
            Some((WorkUnit::AdaptiveRow { pass, y }, UnitData::Row(px)))
        }
        _ => None,
    }
}

/// A batch's units, or None when it is not whole or not of this fingerprint.
fn decode_batch(bytes: &[u8], hash: u64) -> Option<Vec<(WorkUnit, UnitData)>> {
    let (body, sum) = bytes.split_at(bytes.len().checked_sub(8)?);
    if checksum(body).to_le_bytes() != sum {
        return None;
    }
    let mut r = Reader(body);
    if r.take(8)? != MAGIC || r.u32()? != FORMAT || r.u64()? != hash {
        return None;
    }
    let n = r.u32()?;
    let mut out = Vec::new();
    for _ in 0..n {
        out.push(decode_unit(&mut r)?);
    }
    r.0.is_empty().then_some(out)
}

/// Runs `render` with the checkpoint `dir` for work `fp` (none when `dir` is None), noting
/// what was found; returns its result. The pending units are saved before it returns when the
/// render was cancelled or failed (`complete` says whether it finished).
pub fn with_checkpoint<T>(
    dir: Option<&Path>,
    fp: &Fingerprint,
    observer: &dyn crate::Observer,
    render: impl FnOnce(Option<&dyn Checkpoint>) -> Result<T>,
    complete: impl Fn(&T) -> bool,
) -> Result<T> {
    let Some(dir) = dir else { return render(None) };
    let (store, opened) = Store::open(dir, fp)?;
    match &opened {
        Opened::Fresh => {}
        Opened::Resumed(n) => {
            observer.note(&format!("checkpoint {}: resuming with {n} finished units", dir.display()))
        }
        Opened::Replaced(why) => observer.note(&format!(
            "checkpoint {} was made with other settings ({why}); starting afresh",
            dir.display()
        )),
    }
    let result = render(Some(&store));
    let finished = result.as_ref().is_ok_and(&complete);
    if let Err(e) = store.finish(!finished) {
        observer.note(&format!("warning: {e}"));
    }
    // A render refused before it saved anything (a limit, a bad setting) leaves no checkpoint
    // behind to be reported as stale by the next run.
    if result.as_ref().is_err_and(|e| !e.is_cancelled()) && !holds_work(dir) {
        let _ = std::fs::remove_dir_all(dir);
    }
    result
}

/// True when a checkpoint folder holds a batch of saved work (more than its header).
fn holds_work(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .map(|entries| entries.flatten().any(|e| e.file_name() != "header.json"))
        .unwrap_or(false)
}

/// The line a cancelled render adds: where its finished work is and how to go on.
pub fn resume_hint(dir: Option<&Path>) -> String {
    match dir {
        Some(d) => format!(
            "; the checkpoint {} keeps the finished work: run the same command again to resume",
            d.display()
        ),
        None => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("inlay_ckp_{tag}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn tile(seed: f32) -> UnitData {
        let mut p = Passes::new(3, 2, 4);
        p.beauty[1] = Vec3::new(seed, -0.0, f32::MIN_POSITIVE);
        p.depth[5] = 7.25;
        let mut l = p.clone();
        l.mask[0] = 0.5;
        UnitData::Tile { full: p, local: Some(l) }
    }

    #[test]
    fn units_round_trip_bit_for_bit_and_another_fingerprint_is_replaced() {
        let d = dir("round");
        let mut fp = Fingerprint::new("test");
        fp.setting("spp", 16);
        let unit = WorkUnit::Tile(Region { x0: 16, y0: 0, x1: 19, y1: 2 });
        let row = WorkUnit::AdaptiveRow { pass: 1, y: 9 };
        let mut st = PixelState::default();
        st.full[3] = 1.5;
        st.n = 4;
        st.moments = [1.0, -3.0, 1e-300, 2.0, 3.0];
        {
            let (s, opened) = Store::open(&d, &fp).unwrap();
            assert_eq!(opened, Opened::Fresh);
            s.finished(&unit, tile(0.1));
            s.finished(&row, UnitData::Row(vec![st; 2]));
            assert_eq!(s.finish(true).unwrap().units, 2);
        }
        let (s, opened) = Store::open(&d, &fp).unwrap();
        assert_eq!(opened, Opened::Resumed(2));
        let Some(UnitData::Tile { full, local: Some(l) }) = s.restore(&unit) else { panic!("tile kept") };
        let UnitData::Tile { full: want, local: Some(wl) } = tile(0.1) else { unreachable!() };
        assert_eq!(full.beauty[1].to_array().map(f32::to_bits), want.beauty[1].to_array().map(f32::to_bits));
        assert_eq!((full.depth, l.mask), (want.depth, wl.mask));
        assert!(s.restore(&unit).is_none(), "given back once");
        let Some(UnitData::Row(px)) = s.restore(&row) else { panic!("row kept") };
        assert_eq!(px, vec![st; 2]);
        drop(s);
        // Another spp: replaced, and the line names the change.
        let mut fp2 = Fingerprint::new("test");
        fp2.setting("spp", 32);
        let (s, opened) = Store::open(&d, &fp2).unwrap();
        assert_eq!(opened, Opened::Replaced("spp 16 → 32".into()));
        assert!(s.restore(&unit).is_none());
        drop(s);
        // The same settings and another scene file: named as such.
        let mut fp3 = Fingerprint::new("test");
        fp3.bytes("the scene file", b"{\"spp\": 32}").bytes("the scene", b"a").setting("spp", 32);
        Store::open(&d, &fp3).unwrap();
        let mut fp4 = Fingerprint::new("test");
        fp4.bytes("the scene file", b"{\"spp\": 32 }").bytes("the scene", b"b").setting("spp", 32);
        let (_, opened) = Store::open(&d, &fp4).unwrap();
        assert_eq!(opened, Opened::Replaced("the scene file changed".into()));
        remove(&d).unwrap();
        assert!(!d.exists());
    }

    #[test]
    fn folder_names_stay_within_what_file_systems_allow() {
        let long = format!("/tmp/{}é.exr", "n".repeat(250));
        let a = Checkpointing::Beside.folder(Path::new(&long), "").unwrap();
        let b = Checkpointing::Beside.folder(Path::new(&long.replace(".exr", "x.exr")), "").unwrap();
        let name = a.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.len() <= 255 && name.ends_with(".checkpoint"), "{name}");
        assert_ne!(a, b, "two long names keep two folders");
        let short = Checkpointing::Beside.folder(Path::new("/tmp/out.exr"), ".rows_0-9").unwrap();
        assert_eq!(short, Path::new("/tmp/out.exr.rows_0-9.checkpoint"));
    }

    #[test]
    fn a_damaged_batch_is_skipped() {
        let d = dir("damaged");
        let fp = Fingerprint::new("test");
        let a = WorkUnit::Tile(Region { x0: 0, y0: 0, x1: 3, y1: 2 });
        let b = WorkUnit::Tile(Region { x0: 3, y0: 0, x1: 6, y1: 2 });
        {
            let (s, _) = Store::open(&d, &fp).unwrap();
            s.finished(&a, tile(1.0));
            s.finish(true).unwrap();
        }
        {
            let (s, _) = Store::open(&d, &fp).unwrap();
            s.finished(&b, tile(2.0));
            s.finish(true).unwrap();
        }
        let second = d.join("batch_000002.bin");
        let mut bytes = std::fs::read(&second).unwrap();
        bytes[40] ^= 1;
        std::fs::write(&second, bytes).unwrap();
        let (s, opened) = Store::open(&d, &fp).unwrap();
        assert_eq!(opened, Opened::Resumed(1));
        assert!(s.restore(&a).is_some() && s.restore(&b).is_none());
        drop(s);
        remove(&d).unwrap();
    }
}
