//! Loading and validating a scene: parse, resolve paths, load the camera, maps and meshes.

use std::path::Path;
use std::sync::Arc;

use glam::DVec3;
use inlay_core::{Image, PinholeCamera, Rgb};
use inlay_io::read_rgb;

use crate::ctx::{check_colour, LoadCtx};
use crate::error::SceneError;
use crate::loaded::{EnvironmentSource, LoadedScene};
use crate::objects::load_objects;
use crate::schema::{CameraSpec, EnvironmentSpec, GroundSpec, LightSpec, LightsField, SceneFile};
use crate::settings::SettingOrigin;

#[derive(Clone, Copy)]
enum Syntax {
    Json,
    Toml,
}

/// Loads a scene file (`.json` or `.toml`) and every asset it names. A mesh `path` holding
/// the frame pattern `%04d` is an error here: load a frame with [`load_scene_frame`].
pub fn load_scene(path: &Path) -> Result<LoadedScene, SceneError> {
    load_file(path, None)
}

/// Loads a scene like [`load_scene`] for video frame `frame`: `%04d` in every object's mesh
/// `path` becomes the frame number zero-padded to four digits (CONVENTIONS.md; `-7` gives
/// `-007` like C's printf), so a per-frame mesh sequence (`cloth/frame_%04d.obj`) can be an
/// object.
pub fn load_scene_frame(path: &Path, frame: i64) -> Result<LoadedScene, SceneError> {
    load_file(path, Some(frame))
}

fn load_file(path: &Path, frame: Option<i64>) -> Result<LoadedScene, SceneError> {
    // A regular file within the text limit (inlay_io's bounded read).
    let text = inlay_io::read_text(path).map_err(|e| SceneError::Asset {
        file: path.to_path_buf(),
        key: String::new(),
        source: Box::new(e),
    })?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let syntax = match path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()) {
        Some(e) if e == "toml" => Syntax::Toml,
        _ => Syntax::Json,
    };
    load_with(&text, syntax, &base, path, frame)
}

/// Loads a scene from text (`toml = true` for TOML); relative paths resolve against `base_dir`.
pub fn load_scene_str(text: &str, toml: bool, base_dir: &Path) -> Result<LoadedScene, SceneError> {
    let syntax = if toml { Syntax::Toml } else { Syntax::Json };
    load_with(
        text,
        syntax,
        base_dir,
        &base_dir.join(if toml { "<scene>.toml" } else { "<scene>.json" }),
        None,
    )
}

/// A schema error at `key`; an unknown key names itself and lists the valid ones.
fn schema_error(file: &Path, key: String, message: String) -> SceneError {
    let (key, message) = inlay_core::names::unknown_key(&key, &message).unwrap_or((key, message));
    SceneError::Schema { file: file.to_path_buf(), key, message }
}

fn parse(text: &str, syntax: Syntax, file: &Path) -> Result<SceneFile, SceneError> {
    let schema_err = |key: String, message: String| schema_error(file, key, message);
    match syntax {
        Syntax::Json => {
            let mut de = serde_json::Deserializer::from_str(text);
            serde_path_to_error::deserialize(&mut de).map_err(|e| {
                let key = e.path().to_string();
                schema_err(key, e.into_inner().to_string())
            })
        }
        Syntax::Toml => {
            let de = toml::Deserializer::new(text);
            serde_path_to_error::deserialize(de).map_err(|e| {
                let key = e.path().to_string();
                schema_err(key, e.into_inner().message().to_string())
            })
        }
    }
}

/// Parses, validates and loads: the camera, render settings, environment, ground, lights,
/// objects and plate, in that order (the first problem found is the error).
fn load_with(
    text: &str,
    syntax: Syntax,
    base: &Path,
    file: &Path,
    frame: Option<i64>,
) -> Result<LoadedScene, SceneError> {
    let mut sf = parse(text, syntax, file)?;
    let ctx = LoadCtx { file, base, frame, notes: Default::default() };
    let camera = load_camera(&ctx, &mut sf.camera)?;
    // The render settings: one checker, its errors placed in this file.
    sf.render.validate(SettingOrigin::Scene).map_err(|e| match e {
        SceneError::Setting { key, message } => ctx.invalid(&key, message),
        other => other,
    })?;
    let environment = load_environment(&ctx, sf.environment.as_mut())?;
    let ground_texture = load_ground(&ctx, sf.ground.as_mut())?;
    load_lights(&ctx, &mut sf.lights)?;
    let (meshes, spheres) = load_objects(&ctx, &mut sf.objects, &sf.render)?;
    if let Some(p) = &sf.plate {
        sf.plate = Some(ctx.resolve(p).to_string_lossy().into_owned());
    }
    Ok(LoadedScene {
        file: sf,
        source: file.to_path_buf(),
        camera,
        environment,
        ground_texture,
        meshes,
        spheres,
        camera_keys: Vec::new(),
        notes: ctx.notes.into_inner(),
    })
}

/// The camera, inline or from a file (whose path is then resolved in place).
fn load_camera(ctx: &LoadCtx, spec: &mut CameraSpec) -> Result<PinholeCamera, SceneError> {
    let camera = match spec {
        CameraSpec::Inline(c) => c.clone(),
        CameraSpec::Path(p) => {
            let cp = ctx.resolve(p);
            let text = inlay_io::read_text(&cp).map_err(|e| ctx.asset("camera", e))?;
            let cam: PinholeCamera = parse_json_file(&text, &cp)?;
            *spec = CameraSpec::Path(cp.to_string_lossy().into_owned());
            cam
        }
    };
    camera.validate().map_err(|m| ctx.invalid("camera", m))?;
    Ok(camera)
}

/// JSON text of a file the scene names (camera, lights), with schema errors naming that file.
fn parse_json_file<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T, SceneError> {
    let mut de = serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(&mut de)
        .map_err(|e| schema_error(path, e.path().to_string(), e.into_inner().to_string()))
}

/// The environment's radiance source; a map's path is resolved in place.
fn load_environment(
    ctx: &LoadCtx,
    env: Option<&mut EnvironmentSpec>,
) -> Result<Option<EnvironmentSource>, SceneError> {
    let Some(env) = env else { return Ok(None) };
    if !env.intensity.is_finite() || env.intensity < 0.0 {
        return Err(
            ctx.invalid("environment.intensity", format!("must be finite and >= 0, got {}", env.intensity))
        );
    }
    if !env.rotation_deg.is_finite() {
        return Err(ctx.invalid("environment.rotation_deg", "must be finite".into()));
    }
    match (&env.path, env.radiance) {
        (Some(p), None) => {
            let pp = ctx.resolve(p);
            let img = read_rgb(&pp).map_err(|e| ctx.asset("environment.path", e))?;
            if img.data.iter().any(|c| !c.is_finite() || c.min_element() < 0.0) {
                return Err(ctx.invalid(
                    "environment.path",
                    format!("{} has negative or non-finite radiance", pp.display()),
                ));
            }
            env.path = Some(pp.to_string_lossy().into_owned());
            Ok(Some(EnvironmentSource::Map(Arc::new(img))))
        }
        (None, Some(r)) => {
            check_colour(&r, false).map_err(|m| ctx.invalid("environment.radiance", m))?;
            Ok(Some(EnvironmentSource::Constant(Rgb::from_array(r))))
        }
        _ => Err(ctx.invalid("environment", "give exactly one of `path` and `radiance`".into())),
    }
}

/// The ground's albedo texture, if it has one; its path is resolved in place.
fn load_ground(
    ctx: &LoadCtx,
    ground: Option<&mut GroundSpec>,
) -> Result<Option<Arc<Image<Rgb>>>, SceneError> {
    let Some(g) = ground else { return Ok(None) };
    if !(g.size.is_finite() && g.size > 0.0) {
        return Err(ctx.invalid("ground.size", format!("must be a positive number, got {}", g.size)));
    }
    if !g.z.is_finite() {
        return Err(ctx.invalid("ground.z", "must be finite".into()));
    }
    check_colour(&g.albedo, true).map_err(|m| ctx.invalid("ground.albedo", m))?;
    let Some(t) = &g.texture else { return Ok(None) };
    let tp = ctx.resolve(t);
    let texture = Arc::new(read_rgb(&tp).map_err(|e| ctx.asset("ground.texture", e))?);
    g.texture = Some(tp.to_string_lossy().into_owned());
    Ok(Some(texture))
}

/// The lights, inline or from the file `inlay probe --lights` writes (read in place), checked.
fn load_lights(ctx: &LoadCtx, lights: &mut LightsField) -> Result<(), SceneError> {
    if let LightsField::Path(lp) = lights {
        let path = ctx.resolve(lp);
        let text = inlay_io::read_text(&path).map_err(|e| ctx.asset("lights", e))?;
        *lights = LightsField::List(parse_json_file(&text, &path)?);
    }
    for (i, l) in lights.list().iter().enumerate() {
        let LightSpec::Distant { direction, solid_angle_sr, radiance } = l;
        let key = format!("lights[{i}]");
        if DVec3::from_array(*direction).length() == 0.0 || direction.iter().any(|v| !v.is_finite()) {
            return Err(ctx.invalid(&format!("{key}.direction"), "must be a finite, non-zero vector".into()));
        }
        if !(*solid_angle_sr > 0.0 && *solid_angle_sr < std::f64::consts::TAU) {
            return Err(ctx.invalid(
                &format!("{key}.solid_angle_sr"),
                format!("must be in (0, 2π), got {solid_angle_sr}"),
            ));
        }
        check_colour(radiance, false).map_err(|m| ctx.invalid(&format!("{key}.radiance"), m))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;

    fn dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!("inlay-scene-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    const CAMERA: &str = r#""camera": {"width": 64, "height": 48, "K": [[60,0,31.5],[0,60,23.5],[0,0,1]],
        "R": [[1,0,0],[0,0,-1],[0,1,0]], "t": [0, 0.5, 4]}"#;

    #[test]
    fn minimal_scene_has_default_ground_and_render() {
        let s = load_scene_str(&format!("{{{CAMERA}}}"), false, &dir()).unwrap();
        assert!(s.file.ground.is_some());
        assert_eq!(s.file.render.spp, 64);
        assert_eq!(s.file.render.max_depth, 8);
    }

    #[test]
    fn null_ground_means_none() {
        let s = load_scene_str(&format!("{{{CAMERA}, \"ground\": null}}"), false, &dir()).unwrap();
        assert!(s.file.ground.is_none());
    }

    #[test]
    fn unknown_material_lists_valid_names_and_key() {
        let text = format!(
            "{{{CAMERA}, \"objects\": [{{\"type\": \"sphere\", \"center\": [0,0,1], \"radius\": 1, \"material\": {{\"type\": \"plastik\"}}}}]}}"
        );
        let e = load_scene_str(&text, false, &dir()).unwrap_err().to_string();
        assert!(e.contains("objects[0].material"), "{e}");
        assert!(e.contains("plastik") && e.contains("roughplastic") && e.contains("dielectric"), "{e}");
    }

    #[test]
    fn malformed_json_names_the_file() {
        let e = load_scene_str("{\"camera\": ", false, &dir()).unwrap_err().to_string();
        assert!(e.contains("<scene>.json"), "{e}");
    }

    #[test]
    fn missing_mesh_names_key_and_file() {
        let text = format!("{{{CAMERA}, \"objects\": [{{\"type\": \"mesh\", \"path\": \"nope.obj\"}}]}}");
        let e = load_scene_str(&text, false, &dir()).unwrap_err().to_string();
        assert!(e.contains("objects[0].path") && e.contains("nope.obj"), "{e}");
    }

    #[test]
    fn lights_load_from_a_file() {
        let d = dir();
        std::fs::write(
            d.join("lights.json"),
            r#"[{"type": "distant", "direction": [0, 0, 1], "solid_angle_sr": 0.001, "radiance": [5, 5, 5]}]"#,
        )
        .unwrap();
        let s = load_scene_str(&format!("{{{CAMERA}, \"lights\": \"lights.json\"}}"), false, &d).unwrap();
        assert_eq!(s.file.lights.list().len(), 1);
        let e = load_scene_str(&format!("{{{CAMERA}, \"lights\": \"none.json\"}}"), false, &d).unwrap_err();
        assert!(e.to_string().contains("none.json"), "{e}");
    }

    #[test]
    fn toml_scene_loads() {
        let text = r#"
            [camera]
            width = 32
            height = 24
            K = [[30.0, 0.0, 15.5], [0.0, 30.0, 11.5], [0.0, 0.0, 1.0]]
            R = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
            t = [0.0, 0.5, 4.0]
            [environment]
            radiance = [1.0, 1.0, 1.0]
            [[objects]]
            type = "sphere"
            center = [0.0, 0.0, 0.5]
            radius = 0.5
            [render]
            spp = 4
        "#;
        let s = load_scene_str(text, true, &dir()).unwrap();
        assert_eq!(s.spheres.len(), 1);
        assert_eq!(s.file.render.spp, 4);
        assert!(matches!(s.environment, Some(EnvironmentSource::Constant(_))));
    }

    /// The error for `text` (JSON or TOML) must name `key` as an unknown key and list `valid`.
    fn unknown(text: &str, toml: bool, key: &str, valid: &[&str]) {
        let e = load_scene_str(text, toml, &dir()).unwrap_err().to_string();
        let file = if toml { "<scene>.toml" } else { "<scene>.json" };
        assert!(e.contains(&format!("{file}: {key}: unknown key (valid: ")), "{key}: {e}");
        for v in valid {
            assert!(e.contains(v), "{key}: {v} not listed: {e}");
        }
    }

    #[test]
    fn unknown_keys_are_refused_at_every_level() {
        let obj = r#""type": "sphere", "center": [0,0,1], "radius": 1"#;
        let cases: Vec<(String, &str, Vec<&str>)> = vec![
            (format!("{{{CAMERA}, \"objekts\": []}}"), "objekts", vec!["camera", "objects", "render", "ground"]),
            (format!("{{{CAMERA}, \"rendr\": {{}}}}"), "rendr", vec!["render"]),
            (format!("{{{CAMERA}, \"ground\": {{\"bogus\": 1}}}}"), "ground.bogus", vec!["albedo", "size"]),
            (format!("{{{CAMERA}, \"ground\": {{\"polygon\": []}}}}"), "ground.polygon", vec!["texture"]),
            (format!("{{{CAMERA}, \"render\": {{\"sp\": 4}}}}"), "render.sp", vec!["spp", "max_depth"]),
            (
                format!("{{{CAMERA}, \"render\": {{\"nosie\": 0.1}}}}"),
                "render.nosie",
                vec!["noise", "min_spp"],
            ),
            (
                format!("{{{CAMERA}, \"environment\": {{\"radiance\": [1,1,1], \"rotation\": 3}}}}"),
                "environment.rotation",
                vec!["rotation_deg"],
            ),
            (format!("{{{CAMERA}, \"objects\": [{{{obj}, \"radius_m\": 1}}]}}"), "objects[0].radius_m", vec!["radius"]),
            (
                format!("{{{CAMERA}, \"objects\": [{{{obj}, \"material\": {{\"type\": \"diffuse\", \"albdo\": [1,1,1]}}}}]}}"),
                "objects[0].material.albdo",
                vec!["albedo", "texture"],
            ),
            (
                format!("{{{CAMERA}, \"objects\": [{{{obj}, \"transform\": {{\"rotate\": [0,0,9]}}}}]}}"),
                "objects[0].transform.rotate",
                vec!["rotate_deg", "translate", "scale"],
            ),
            (
                format!("{{{CAMERA}, \"objects\": [{{{obj}, \"animation\": {{\"keys\": [], \"interp\": \"linear\"}}}}]}}"),
                "objects[0].animation.interp",
                vec!["interpolation", "keys"],
            ),
            (
                format!("{{{CAMERA}, \"objects\": [{{{obj}, \"animation\": {{\"keys\": [{{\"frame\": 0, \"rot\": [0,0,0]}}]}}}}]}}"),
                "objects[0].animation.keys[0].rot",
                vec!["rotate_deg", "frame"],
            ),
            (
                format!("{{{CAMERA}, \"lights\": [{{\"type\": \"distant\", \"direction\": [0,0,1], \"solid_angle_sr\": 0.01, \"radiance\": [1,1,1], \"colour\": 1}}]}}"),
                "lights[0].colour",
                vec!["direction", "radiance", "pixels"],
            ),
            (format!("{{{CAMERA}, \"local\": {{\"ground_pixel\": []}}}}"), "local.ground_pixel", vec!["ground_pixels"]),
            (
                format!("{{{CAMERA}, \"sequence\": {{\"frames\": \"1-2\", \"plates\": \"p%04d.exr\", \"fps\": 3}}}}"),
                "sequence.fps",
                vec!["frames", "plates", "cameras"],
            ),
            (
                r#"{"camera": {"width": 64, "height": 48, "K": [[60,0,31.5],[0,60,23.5],[0,0,1]],
                    "R": [[1,0,0],[0,0,-1],[0,1,0]], "t": [0, 0.5, 4], "distortion": [0,0,0,0,0]}}"#
                    .to_string(),
                "camera.distortion",
                vec!["width", "K", "dist"],
            ),
        ];
        for (text, key, valid) in &cases {
            unknown(text, false, key, valid);
        }
        let toml_cam = "[camera]\nwidth = 32\nheight = 24\nK = [[30.0, 0.0, 15.5], [0.0, 30.0, 11.5], [0.0, 0.0, 1.0]]\n\
            R = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]\nt = [0.0, 0.5, 4.0]\n";
        unknown(&format!("{toml_cam}[rendr]\nspp = 4\n"), true, "rendr", &["render"]);
        unknown(&format!("{toml_cam}[ground]\nbogus = 1\n"), true, "ground.bogus", &["albedo"]);
        unknown(
            &format!("{toml_cam}[[objects]]\ntype = \"sphere\"\nradius = 1.0\ncentre = [0.0, 0.0, 1.0]\n"),
            true,
            "objects[0].centre",
            &["center"],
        );
        unknown(
            &format!("{toml_cam}[[objects]]\ntype = \"sphere\"\nradius = 1.0\n[objects.material]\ntype = \"mirror\"\ntint = [1.0, 1.0, 1.0]\n"),
            true,
            "objects[0].material.tint",
            &["albedo"],
        );
        unknown(&format!("extra = 1\n{toml_cam}"), true, "extra", &["camera"]);
        unknown(&toml_cam.replace("t = [", "tt = 1\nt = ["), true, "camera.tt", &["dist"]);
    }

    #[test]
    fn probe_lights_files_and_calibrate_cameras_still_load() {
        let d = dir();
        // `inlay probe --lights` records the region's pixel count.
        std::fs::write(
            d.join("probe_lights.json"),
            r#"[{"type": "distant", "direction": [0, 0, 1], "solid_angle_sr": 0.001, "radiance": [5, 5, 5], "pixels": 12}]"#,
        )
        .unwrap();
        let s =
            load_scene_str(&format!("{{{CAMERA}, \"lights\": \"probe_lights.json\"}}"), false, &d).unwrap();
        assert_eq!(s.file.lights.list().len(), 1);
        // A camera file may be `inlay calibrate`'s report (extra keys beside the camera's).
        std::fs::write(
            d.join("calibrated.json"),
            r#"{"width": 64, "height": 48, "K": [[60,0,31.5],[0,60,23.5],[0,0,1]], "dist": [0,0,0,0,0],
                "R": [[1,0,0],[0,0,-1],[0,1,0]], "t": [0, 0.5, 4], "rms_px": 0.1, "views": []}"#,
        )
        .unwrap();
        let s = load_scene_str(r#"{"camera": "calibrated.json"}"#, false, &d).unwrap();
        assert_eq!(s.camera.width, 64);
        // A lights file with a typo is refused, naming that file.
        std::fs::write(
            d.join("typo_lights.json"),
            r#"[{"type": "distant", "direction": [0, 0, 1], "solid_angle": 0.001, "radiance": [5, 5, 5]}]"#,
        )
        .unwrap();
        let e = load_scene_str(&format!("{{{CAMERA}, \"lights\": \"typo_lights.json\"}}"), false, &d)
            .unwrap_err()
            .to_string();
        assert!(e.contains("typo_lights.json: [0].solid_angle: unknown key (valid: "), "{e}");
    }

    #[test]
    fn bad_values_are_rejected_with_keys() {
        let text = format!("{{{CAMERA}, \"render\": {{\"spp\": 0}}}}");
        assert!(load_scene_str(&text, false, &dir()).unwrap_err().to_string().contains("render.spp"));
        let text = format!("{{{CAMERA}, \"ground\": {{\"albedo\": [0.5, 1.5, 0.5]}}}}");
        assert!(load_scene_str(&text, false, &dir()).unwrap_err().to_string().contains("ground.albedo"));
        let text = format!("{{{CAMERA}, \"render\": {{\"split\": 9}}}}");
        let e = load_scene_str(&text, false, &dir()).unwrap_err().to_string();
        assert!(e.contains("<scene>.json: render.split: must be 1 to 8"), "{e}");
        let text = format!("{{{CAMERA}, \"render\": {{\"filter\": \"gaussian\"}}}}");
        let e = load_scene_str(&text, false, &dir()).unwrap_err().to_string();
        assert!(e.contains("render.filter") && e.contains("box"), "{e}");
    }
}
