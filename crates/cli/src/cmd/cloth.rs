//! `inlay cloth`: simulate a mass–spring cloth against colliders and write a mesh per frame.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use glam::DVec3;
use inlay_sim::{simulate, ClothSpec, Collider, SimError, TriangleMesh};

/// Simulate a cloth (mass–spring, Provot's strain limit, friction and collisions) and write
/// `DIR/cloth_0000.obj` … one mesh per frame, ready for a scene's `objects`.
///
/// Colliders: `sphere:X,Y,Z,R`, `plane:PX,PY,PZ,NX,NY,NZ` (a point and the normal) or
/// `mesh:PATH` (OBJ, PLY, glTF, in world coordinates). The spec is a JSON `ClothSpec`; keys left
/// out take their defaults (see crates/sim/src/spec.rs).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Cloth spec (JSON).
    pub spec: PathBuf,
    /// A collider (repeatable).
    #[arg(long = "collider")]
    pub colliders: Vec<String>,
    /// Frames to write (frame 0 is the initial state).
    #[arg(long, default_value_t = 24, value_parser = clap::value_parser!(u32).range(1..))]
    pub frames: u32,
    /// Integration steps per frame (at most 100000).
    #[arg(long, default_value_t = 50,
          value_parser = clap::value_parser!(u32).range(1..=inlay_sim::spec::MAX_SUBSTEPS as i64))]
    pub substeps: u32,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

fn numbers(spec: &str, what: &str, n: usize) -> Result<Vec<f64>> {
    let v: Vec<f64> = spec
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--collider {what}:{spec}: numbers expected"))?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        bail!("--collider {what}:{spec}: {n} finite numbers expected");
    }
    Ok(v)
}

/// Parses one `--collider` value.
pub fn parse_collider(s: &str) -> Result<Collider> {
    let (kind, rest) =
        s.split_once(':').with_context(|| format!("--collider {s:?}: expected KIND:VALUES"))?;
    match kind {
        "sphere" => {
            let v = numbers(rest, kind, 4)?;
            if v[3] <= 0.0 {
                bail!("--collider {s}: the radius must be positive");
            }
            Ok(Collider::sphere(DVec3::new(v[0], v[1], v[2]), v[3]))
        }
        "plane" => {
            let v = numbers(rest, kind, 6)?;
            let n = DVec3::new(v[3], v[4], v[5]);
            if n.length() == 0.0 {
                bail!("--collider {s}: the normal must not be zero");
            }
            Ok(Collider::plane(DVec3::new(v[0], v[1], v[2]), n.normalize()))
        }
        "mesh" => {
            // A collider uses only the geometry: material notes do not apply.
            let parts = inlay_io::load_mesh(std::path::Path::new(rest))?.meshes;
            let mut positions = Vec::new();
            let mut triangles = Vec::new();
            for p in &parts {
                let base = positions.len() as u32;
                positions
                    .extend(p.positions.iter().map(|q| DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64)));
                triangles.extend(p.indices.iter().map(|t| t.map(|i| i + base)));
            }
            let mesh = TriangleMesh::new(positions, &triangles)
                .with_context(|| format!("--collider {s}: the mesh has no usable triangles"))?;
            Ok(Collider::mesh(mesh))
        }
        other => bail!("--collider {s}: unknown kind {other:?} (valid: sphere, plane, mesh)"),
    }
}

/// Runs `inlay cloth`.
pub fn run(a: Args) -> Result<()> {
    let text = inlay_io::read_text(&a.spec)?;
    let spec = ClothSpec::from_json(&text).with_context(|| a.spec.display().to_string())?;
    let colliders: Vec<Collider> = a.colliders.iter().map(|c| parse_collider(c)).collect::<Result<_>>()?;
    let t0 = std::time::Instant::now();
    // Every frame is checked (finite, within limits) before any is written.
    let frames = simulate(&spec, &colliders, a.frames as usize, a.substeps).map_err(|e| match e {
        SimError::TooManyFrames(_) => anyhow::Error::new(e).context(format!("--frames {}", a.frames)),
        e => e.into(),
    })?;
    let secs = t0.elapsed().as_secs_f64();
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    for (f, frame) in frames.iter().enumerate() {
        let p = a.out.join(format!("cloth_{f:04}.obj"));
        inlay_io::mesh_write::write_obj(&p, &frame.to_mesh_data())?;
    }
    eprintln!(
        "cloth: {} frames ({} steps) in {secs:.2} s; wrote {}/cloth_0000.obj … cloth_{:04}.obj",
        frames.len(),
        (frames.len().saturating_sub(1)) * a.substeps as usize,
        a.out.display(),
        frames.len().saturating_sub(1)
    );
    Ok(())
}
