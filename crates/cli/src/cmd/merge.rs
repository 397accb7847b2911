//! `inlay merge`: assemble tiles rendered with `inlay render --tile I/N` into the frame.

use std::path::PathBuf;

use anyhow::{bail, Result};
use inlay_composite::PreviewExposure;
use inlay_io::exr_io::TileTag;

/// Sum tile renders (`inlay render --tile I/N`, full-size EXRs that are zero outside their
/// band) into the whole frame: every pixel is rendered by exactly one tile, so the sum is
/// identical to rendering the frame at once. All passes (layers) are merged. Every tile of the
/// frame must be given once: each carries its index, count, frame and render in its header,
/// and duplicates, missing tiles and tiles of different renders are refused.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The tile EXRs.
    #[arg(required = true)]
    pub tiles: Vec<PathBuf>,
    /// The merged EXR.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `inlay merge`.
pub fn run(a: Args) -> Result<()> {
    if inlay_io::ImageFormat::from_path(&a.out)? != inlay_io::ImageFormat::Exr {
        bail!("{}: merge writes EXR (the tiles' format)", a.out.display());
    }
    inlay_pipeline::check_outputs([a.out.as_path()], None)?;
    check_tiles(&a.tiles)?;
    let (w, h, mut sum) = inlay_io::exr_io::read_exr_channels(&a.tiles[0])?;
    for t in &a.tiles[1..] {
        let (tw, th, channels) = inlay_io::exr_io::read_exr_channels(t)?;
        if (tw, th) != (w, h) {
            bail!("{}: {tw}x{th} tile, but {} is {w}x{h}", t.display(), a.tiles[0].display());
        }
        let names: Vec<&String> = channels.iter().map(|(n, _)| n).collect();
        let expected: Vec<&String> = sum.iter().map(|(n, _)| n).collect();
        if names != expected {
            bail!("{}: channels {names:?} differ from the first tile's {expected:?}", t.display());
        }
        for ((_, acc), (_, v)) in sum.iter_mut().zip(&channels) {
            for (x, y) in acc.iter_mut().zip(v) {
                *x += *y;
            }
        }
    }
    // Regroup `layer.channel` names into layers (unprefixed channels are the beauty).
    let mut layers: Vec<inlay_io::Layer> = Vec::new();
    for (name, values) in sum {
        let (layer, channel) = match name.rsplit_once('.') {
            Some((l, c)) => (l.to_string(), c.to_string()),
            None => ("beauty".to_string(), name.clone()),
        };
        match layers.iter_mut().find(|l| l.name == layer) {
            Some(l) => {
                let n = l.channels.len();
                let mut data = Vec::with_capacity(values.len() * (n + 1));
                for (i, v) in values.iter().enumerate() {
                    data.extend_from_slice(&l.data[i * n..(i + 1) * n]);
                    data.push(*v);
                }
                l.channels.push(channel);
                l.data = data;
            }
            None => layers.push(inlay_io::Layer {
                name: layer,
                channels: vec![channel],
                width: w,
                height: h,
                data: values,
            }),
        }
    }
    // The beauty first, its channels as R, G, B.
    layers.sort_by_key(|l| l.name != "beauty");
    for l in &mut layers {
        let order = ["R", "G", "B", "A", "X", "Y", "Z"];
        let rank = |c: &String| order.iter().position(|o| o == c).unwrap_or(order.len());
        let mut idx: Vec<usize> = (0..l.channels.len()).collect();
        idx.sort_by_key(|&i| rank(&l.channels[i]));
        let n = l.channels.len();
        let data: Vec<f32> = (0..w * h)
            .flat_map(|p| idx.iter().map(move |&c| (p, c)))
            .map(|(p, c)| l.data[p * n + c])
            .collect();
        l.channels = idx.iter().map(|&i| l.channels[i].clone()).collect();
        l.data = data;
    }
    inlay_io::exr_io::write_exr_layers(&a.out, &layers)?;
    // Its picture: a render's beauty at exposure 1 (as `inlay render` writes it), an
    // insertion's layers (light units, not the plate's) at the automatic exposure.
    let exposure = if layers.first().is_some_and(|l| l.name == "beauty") {
        PreviewExposure::Scale(1.0)
    } else {
        PreviewExposure::Auto
    };
    inlay_pipeline::preview::write_layers_beside(&a.out, &layers, exposure)?;
    eprintln!("merged {} tiles into {}", a.tiles.len(), a.out.display());
    Ok(())
}

/// Checks the tiles' tags: all of one render (count, frame, size, render) and each index
/// `1..=N` exactly once.
fn check_tiles(tiles: &[PathBuf]) -> Result<()> {
    let mut tags: Vec<TileTag> = Vec::with_capacity(tiles.len());
    for t in tiles {
        let tag = inlay_io::exr_io::read_tile_tag(t)?;
        let Some(tag) = tag else {
            bail!(
                "{}: no tile attributes (inlay.tile.index, inlay.tile.count): not a tile of `inlay render --tile` \
                 or `inlay insert --tile`",
                t.display()
            );
        };
        tags.push(tag);
    }
    let (first, f) = (&tiles[0], &tags[0]);
    for (t, g) in tiles.iter().zip(&tags).skip(1) {
        let (a, b) = (t.display(), first.display());
        if g.count != f.count {
            bail!(
                "{a}: tile {}/{}, but {b} is tile {}/{} (one frame's tiles share N)",
                g.index,
                g.count,
                f.index,
                f.count
            );
        }
        if g.frame != f.frame {
            bail!("{a}: a tile of frame {}, but {b} is of frame {}", g.frame, f.frame);
        }
        if (g.width, g.height) != (f.width, f.height) {
            bail!("{a}: a tile of a {}x{} frame, but {b} is of {}x{}", g.width, g.height, f.width, f.height);
        }
        if g.render != f.render {
            bail!("{a}: a tile of another render ({}) than {b} ({})", g.render, f.render);
        }
    }
    let mut by_index: Vec<Option<usize>> = vec![None; f.count as usize];
    for (i, g) in tags.iter().enumerate() {
        let slot = &mut by_index[g.index as usize - 1];
        if let Some(j) = *slot {
            let same = std::fs::canonicalize(&tiles[i]).ok().zip(std::fs::canonicalize(&tiles[j]).ok());
            if same.is_some_and(|(p, q)| p == q) {
                bail!("{} is given twice (tile {}/{})", tiles[i].display(), g.index, g.count);
            }
            bail!("{} and {} are both tile {}/{}", tiles[j].display(), tiles[i].display(), g.index, g.count);
        }
        *slot = Some(i);
    }
    let missing: Vec<String> =
        (1..=f.count).filter(|&i| by_index[i as usize - 1].is_none()).map(|i| i.to_string()).collect();
    if !missing.is_empty() {
        bail!(
            "missing tile{} {} of {} (frame {}): merge needs every tile",
            if missing.len() > 1 { "s" } else { "" },
            missing.join(", "),
            f.count,
            f.frame
        );
    }
    Ok(())
}
