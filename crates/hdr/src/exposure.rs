//! Exposure values for a bracket: from a times file, from command-line times, or from EXIF.
//!
//! A times file has one entry per line, either `time` (in image order) or `filename time`
//! (matched by file name); `#` starts a comment; a time is a decimal number or a fraction such
//! as `1/250`. Missing, extra (ordered form), repeated or unparsable entries are errors, never
//! silent guesses.

use std::collections::HashMap;

use inlay_io::exif::ExifExposure;

use crate::error::HdrError;

/// Parses one exposure value: `0.004`, `4`, `1/250`, `2.5/1000`.
pub fn parse_time(s: &str) -> Option<f64> {
    let s = s.trim();
    let v = match s.split_once('/') {
        Some((n, d)) => {
            let n: f64 = n.trim().parse().ok()?;
            let d: f64 = d.trim().parse().ok()?;
            n / d
        }
        None => s.parse().ok()?,
    };
    (v.is_finite() && v > 0.0).then_some(v)
}

/// A parsed times file.
#[derive(Clone, Debug, PartialEq)]
pub enum TimesFile {
    /// Lines `time`, in image order.
    Ordered(Vec<f64>),
    /// Lines `filename time`.
    Named(Vec<(String, f64)>),
}

/// Parses a times file's text (see the module docs).
pub fn parse_times(text: &str) -> Result<TimesFile, HdrError> {
    let mut ordered = Vec::new();
    let mut named = Vec::new();
    for (ln, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let parts: Vec<&str> =
            line.split(|c: char| c.is_whitespace() || c == ',').filter(|s| !s.is_empty()).collect();
        let bad = || {
            HdrError::Exposure(format!(
                "times file line {}: cannot read {raw:?} as `time` or `filename time`",
                ln + 1
            ))
        };
        match parts.as_slice() {
            [t] => ordered.push(parse_time(t).ok_or_else(bad)?),
            [name, t] => named.push((name.to_string(), parse_time(t).ok_or_else(bad)?)),
            _ => return Err(bad()),
        }
    }
    match (ordered.is_empty(), named.is_empty()) {
        (true, true) => Err(HdrError::Exposure("times file has no entries".into())),
        (false, true) => Ok(TimesFile::Ordered(ordered)),
        (true, false) => Ok(TimesFile::Named(named)),
        (false, false) => {
            Err(HdrError::Exposure("times file mixes `time` and `filename time` lines; use one form".into()))
        }
    }
}

fn file_name(s: &str) -> &str {
    s.rsplit(['/', '\\']).next().unwrap_or(s)
}

impl TimesFile {
    /// The exposure of each image, in the order of `images` (paths or names; matched by file
    /// name in the `Named` form).
    pub fn for_images(&self, images: &[String]) -> Result<Vec<f64>, HdrError> {
        match self {
            TimesFile::Ordered(v) => {
                if v.len() != images.len() {
                    return Err(HdrError::ExposureCount { images: images.len(), exposures: v.len() });
                }
                Ok(v.clone())
            }
            TimesFile::Named(entries) => {
                let mut map: HashMap<&str, f64> = HashMap::new();
                for (name, t) in entries {
                    if map.insert(file_name(name), *t).is_some() {
                        return Err(HdrError::Exposure(format!("times file lists {name} twice")));
                    }
                }
                images
                    .iter()
                    .map(|img| {
                        map.get(file_name(img)).copied().ok_or_else(|| {
                            HdrError::Exposure(format!("times file has no entry for {}", file_name(img)))
                        })
                    })
                    .collect()
            }
        }
    }
}

/// Relative exposures `t · (ISO/100) / N²` from each image's EXIF. Every image needs an
/// exposure time; f-number and ISO must be present in all images or in none (then they count as
/// f/1 and ISO 100), so that all values are on one scale.
pub fn exposures_from_exif(names: &[String], exif: &[ExifExposure]) -> Result<Vec<f64>, HdrError> {
    if names.len() != exif.len() {
        return Err(HdrError::ExposureCount { images: names.len(), exposures: exif.len() });
    }
    if let Some(i) = exif.iter().position(|e| e.exposure_time_s.is_none()) {
        return Err(HdrError::Exposure(format!(
            "{}: EXIF has no ExposureTime; give --times instead",
            names[i]
        )));
    }
    let check = |what: &str, has: &dyn Fn(&ExifExposure) -> bool| -> Result<(), HdrError> {
        let with = exif.iter().filter(|e| has(e)).count();
        if with != 0 && with != exif.len() {
            let missing: Vec<&str> =
                names.iter().zip(exif).filter(|(_, e)| !has(e)).map(|(n, _)| n.as_str()).collect();
            return Err(HdrError::Exposure(format!(
                "EXIF {what} is missing in {} but present in the other images: exposures would mix scales",
                missing.join(", ")
            )));
        }
        Ok(())
    };
    check("FNumber", &|e| e.f_number.is_some())?;
    check("ISO", &|e| e.iso.is_some())?;
    Ok(exif.iter().map(|e| e.relative_exposure().unwrap_or(f64::NAN)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_forms() {
        assert_eq!(parse_time("1/250"), Some(0.004));
        assert_eq!(parse_time("32"), Some(32.0));
        assert_eq!(parse_time("0"), None);
        assert_eq!(parse_time("x"), None);
        let t = parse_times("32\n16 # comment\n\n1/2\n").unwrap();
        assert_eq!(t, TimesFile::Ordered(vec![32.0, 16.0, 0.5]));
        let imgs: Vec<String> = ["a/x.png", "b/y.png"].iter().map(|s| s.to_string()).collect();
        let t = parse_times("y.png 1/4\nx.png 2\nz.png 9\n").unwrap();
        assert_eq!(t.for_images(&imgs).unwrap(), vec![2.0, 0.25]);
        let e = parse_times("y.png 1\n").unwrap().for_images(&imgs).unwrap_err().to_string();
        assert!(e.contains("x.png"), "{e}");
        let e = parse_times("x.png 1\nx.png 2\n").unwrap().for_images(&imgs).unwrap_err().to_string();
        assert!(e.contains("twice"), "{e}");
        assert!(parse_times("1\nx.png 2\n").is_err());
        assert!(parse_times("1 2 3\n").is_err());
        assert!(parse_times("# nothing\n").is_err());
        assert!(TimesFile::Ordered(vec![1.0]).for_images(&imgs).is_err());
    }

    #[test]
    fn exif_scales_must_agree() {
        let names: Vec<String> = vec!["a".into(), "b".into()];
        let a = ExifExposure { exposure_time_s: Some(0.5), f_number: Some(2.0), iso: Some(200.0) };
        let b = ExifExposure { exposure_time_s: Some(0.25), f_number: Some(2.0), iso: Some(200.0) };
        assert_eq!(exposures_from_exif(&names, &[a, b]).unwrap(), vec![0.25, 0.125]);
        let c = ExifExposure { f_number: None, ..b };
        assert!(exposures_from_exif(&names, &[a, c]).unwrap_err().to_string().contains("FNumber"));
        let d = ExifExposure::default();
        assert!(exposures_from_exif(&names, &[a, d]).unwrap_err().to_string().contains("ExposureTime"));
    }
}
