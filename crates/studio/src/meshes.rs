//! Meshes from the project folder: the OBJ, PLY and glTF files inside it (confined as
//! `/files` is: no `..`, no absolute path, no symlink that leaves it), and the scene object a
//! chosen one becomes.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::Arc;

use axum::extract::State;
use axum::http::StatusCode;
use axum::Json;

use crate::api::{bad, chain, load, Problem};
use crate::{inside, AppState};

/// Folders looked into at most (breadth first, so a large folder deep down cannot hide the
/// project's own `objects/`).
const MAX_FOLDERS: usize = 2000;
/// Files listed at most.
const MAX_LISTED: usize = 500;
/// Folder depth below the project.
const MAX_DEPTH: usize = 8;

/// Whether `name` is a mesh file inlay reads (its extension names one of its mesh formats).
fn is_mesh(name: &Path) -> bool {
    inlay_io::mesh::MeshFormat::from_path(name).is_ok()
}

/// The mesh files inside `root`, relative to it with `/`, sorted; hidden folders and the
/// artifact folder skipped, symlinks not followed.
pub(crate) fn find(root: &Path, out: &str) -> (Vec<String>, bool) {
    let mut found = Vec::new();
    let mut queue = VecDeque::from([(root.to_path_buf(), 0usize)]);
    let mut folders = 0;
    let mut cut = false;
    while let Some((dir, depth)) = queue.pop_front() {
        folders += 1;
        if folders > MAX_FOLDERS {
            cut = true;
            break;
        }
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        let mut entries: Vec<_> = entries.flatten().collect();
        entries.sort_by_key(|e| e.file_name());
        for e in entries {
            let name = e.file_name();
            let Some(name) = name.to_str() else { continue };
            let Ok(kind) = e.file_type() else { continue };
            let path = e.path();
            let Ok(rel) = path.strip_prefix(root) else { continue };
            let rel = rel.to_string_lossy().replace('\\', "/");
            if kind.is_dir() {
                if !name.starts_with('.') && rel != out && depth + 1 < MAX_DEPTH {
                    queue.push_back((path, depth + 1));
                }
            } else if kind.is_file() && is_mesh(&path) {
                if found.len() >= MAX_LISTED {
                    cut = true;
                    break;
                }
                found.push(rel);
            }
        }
    }
    found.sort();
    (found, cut)
}

/// `GET /api/meshes`: the project's mesh files the page can add.
pub(crate) async fn list(State(s): State<Arc<AppState>>) -> Result<Json<serde_json::Value>, Problem> {
    let p = load(&s.root)?;
    let root = s.root.clone();
    let out = p.out.trim_end_matches('/').to_string();
    let (meshes, cut) = tokio::task::spawn_blocking(move || find(&root, &out))
        .await
        .map_err(|e| Problem(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    Ok(Json(serde_json::json!({"meshes": meshes, "cut": cut})))
}

/// Largest side a mesh added at its own scale may have, metres (a larger one, or one smaller
/// than [`SMALLEST_M`], is in other units or a scene of its own: it is scaled to [`FIT_M`]).
const LARGEST_M: f64 = 1.0;
/// Smallest side kept at scale 1.
const SMALLEST_M: f64 = 0.02;
/// The size a mesh of unlikely units is scaled to.
const FIT_M: f64 = 0.1;

/// The scene object for mesh file `rel` of the project: read (so a broken file is refused
/// now), standing on the table at the world origin with its footprint centred there, at its
/// own scale unless that is not a table-top size.
pub(crate) fn object(root: &Path, rel: &str) -> Result<serde_json::Value, Problem> {
    let Some(full) = inside(root, rel) else {
        return Err(Problem(StatusCode::FORBIDDEN, format!("{rel}: not a file inside the project")));
    };
    if !full.is_file() || !is_mesh(&full) {
        return Err(bad(format!("{rel}: not a mesh file (OBJ, PLY, glTF)")));
    }
    let file = inlay_io::load_mesh(&full).map_err(|e| bad(chain(&e)))?;
    let (lo, hi) = bounds(&file).ok_or_else(|| bad(format!("{rel}: the mesh has no vertices")))?;
    let side = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    let scale = if (SMALLEST_M..=LARGEST_M).contains(&side) || side <= 0.0 { 1.0 } else { FIT_M / side };
    let translate = [-scale * 0.5 * (lo[0] + hi[0]), -scale * 0.5 * (lo[1] + hi[1]), -scale * lo[2]];
    let rel = full.strip_prefix(root).unwrap_or(&full).to_string_lossy().replace('\\', "/");
    Ok(serde_json::json!({
        "type": "mesh", "path": rel,
        "transform": {"translate": translate, "rotate_deg": [0.0, 0.0, 0.0], "scale": scale},
        "material": {"type": "diffuse", "albedo": [0.6, 0.6, 0.6]},
    }))
}

/// A mesh file's footprint in its own units: the centre of its bounding box's base (x, y) and
/// half its larger horizontal side.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Footprint {
    pub centre: [f64; 2],
    pub radius: f64,
}

/// Footprints already read, by file and its modification time and length.
type FootprintCache = std::collections::HashMap<(std::path::PathBuf, std::time::SystemTime, u64), Footprint>;

/// The footprint of the project's mesh file `rel` (read once per version of the file); `None`
/// when it is not a readable mesh inside the project.
pub(crate) fn footprint(root: &Path, rel: &str) -> Option<Footprint> {
    static CACHE: std::sync::Mutex<Option<FootprintCache>> = std::sync::Mutex::new(None);
    let full = inside(root, rel)?;
    let meta = std::fs::metadata(&full).ok()?;
    let key = (full.clone(), meta.modified().ok()?, meta.len());
    if let Some(f) = CACHE.lock().ok()?.get_or_insert_with(Default::default).get(&key) {
        return Some(*f);
    }
    let (lo, hi) = bounds(&inlay_io::load_mesh(&full).ok()?)?;
    let f = Footprint {
        centre: [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])],
        radius: 0.5 * (hi[0] - lo[0]).max(hi[1] - lo[1]),
    };
    CACHE.lock().ok()?.get_or_insert_with(Default::default).insert(key, f);
    Some(f)
}

/// The bounding box of every vertex of a mesh file; `None` without vertices.
fn bounds(file: &inlay_io::MeshFile) -> Option<([f64; 3], [f64; 3])> {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for q in file.meshes.iter().flat_map(|m| m.positions.iter()) {
        for k in 0..3 {
            lo[k] = lo[k].min(q[k] as f64);
            hi[k] = hi[k].max(q[k] as f64);
        }
    }
    lo.iter().chain(&hi).all(|v| v.is_finite()).then_some((lo, hi))
}
