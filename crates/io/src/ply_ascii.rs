//! The payload of an ASCII PLY read straight into a mesh's tables: ply-rs parses the header
//! (and binary payloads); its ASCII payload reader builds a grammar parse and a map of named
//! properties per element, which for the Stanford scans (ASCII, tens of thousands of lines)
//! took most of a small insertion's loading time. Here each line is split on whitespace and
//! each value parsed by its declared type (`str::parse`, as ply-rs parses them, so the numbers
//! are the same bits); only what a mesh needs is kept.

use std::path::Path;

use ply_rs_bw::ply::{Header, PropertyType, ScalarType};

use crate::error::IoError;

/// What a PLY mesh carries, before its faces are checked and triangulated.
#[derive(Debug, Default, PartialEq)]
pub(crate) struct PlyTables {
    pub positions: Vec<[f32; 3]>,
    pub normals: Option<Vec<[f32; 3]>>,
    pub uvs: Option<Vec<[f32; 2]>>,
    /// Each face's vertex indices, concatenated, and where each face's run ends.
    pub face_indices: Vec<i64>,
    pub face_ends: Vec<usize>,
}

/// Where a vertex property goes: a position, normal or uv coordinate, or nowhere.
#[derive(Clone, Copy)]
enum Slot {
    Position(usize),
    Normal(usize),
    Uv(usize),
    Skip,
}

/// One value of type `t` (as f64; integers exactly), or a message naming what it is not.
#[inline]
fn parse_scalar(token: &str, t: &ScalarType) -> Result<f64, String> {
    fn num<T: std::str::FromStr + Into<f64>>(token: &str, t: &ScalarType) -> Result<f64, String> {
        token.parse::<T>().map(Into::into).map_err(|_| format!("`{token}` is not a {t:?}"))
    }
    match t {
        ScalarType::Char => num::<i8>(token, t),
        ScalarType::UChar => num::<u8>(token, t),
        ScalarType::Short => num::<i16>(token, t),
        ScalarType::UShort => num::<u16>(token, t),
        ScalarType::Int => num::<i32>(token, t),
        ScalarType::UInt => num::<u32>(token, t),
        ScalarType::Float => num::<f32>(token, t),
        ScalarType::Double => num::<f64>(token, t),
    }
}

/// The mesh tables of the ASCII `payload` (the bytes after `end_header`) that `header`
/// describes: one element a line, in the header's order; vertex positions from `x y z`,
/// normals from `nx ny nz` and uvs from the first pair of `uv_names` when the vertex element
/// declares them, faces from the first of `index_names` (an integer list). Every value is
/// parsed by its type, kept or not.
pub(crate) fn read_tables(
    path: &Path,
    header: &Header,
    payload: &[u8],
    uv_names: &[(&str, &str)],
    index_names: &[&str],
) -> Result<PlyTables, IoError> {
    let text =
        std::str::from_utf8(payload).map_err(|e| IoError::decode(path, format!("not ASCII text: {e}")))?;
    let mut lines = text.lines();
    let mut line_no = 0usize;
    let mut t = PlyTables::default();
    for el in header.elements.values() {
        let props: Vec<(&String, &PropertyType)> =
            el.properties.iter().map(|(k, p)| (k, &p.data_type)).collect();
        let has = |k: &str| el.properties.contains_key(k);
        let vertex = el.name == "vertex";
        let face = el.name == "face";
        // Vertex slots by name; the face's index list by the first name present.
        let uv = uv_names.iter().find(|(u, v)| has(u) && has(v));
        let normals = has("nx") && has("ny") && has("nz");
        let slots: Vec<Slot> = props
            .iter()
            .map(|(k, _)| match k.as_str() {
                "x" => Slot::Position(0),
                "y" => Slot::Position(1),
                "z" => Slot::Position(2),
                "nx" if normals => Slot::Normal(0),
                "ny" if normals => Slot::Normal(1),
                "nz" if normals => Slot::Normal(2),
                k if uv.is_some_and(|(u, _)| *u == k) => Slot::Uv(0),
                k if uv.is_some_and(|(_, v)| *v == k) => Slot::Uv(1),
                _ => Slot::Skip,
            })
            .collect();
        if vertex {
            if let Some(((k, _), _)) = props
                .iter()
                .zip(&slots)
                .find(|((_, ty), slot)| !matches!(slot, Slot::Skip) && matches!(ty, PropertyType::List(..)))
            {
                return Err(IoError::decode(path, format!("vertex 0: property `{k}` is a list")));
            }
        }
        let index_prop = index_names.iter().find_map(|n| props.iter().position(|(k, _)| k.as_str() == *n));
        if vertex {
            for axis in ["x", "y", "z"] {
                if !has(axis) && el.count > 0 {
                    return Err(IoError::decode(path, format!("vertex 0 has no `{axis}` property")));
                }
            }
            t.positions.reserve(el.count);
            if normals {
                t.normals = Some(Vec::with_capacity(el.count));
            }
            if uv.is_some() {
                t.uvs = Some(Vec::with_capacity(el.count));
            }
        }
        if face {
            t.face_ends.reserve(el.count);
            t.face_indices.reserve(el.count * 3);
        }
        for i in 0..el.count {
            let Some(line) = lines.next() else {
                return Err(IoError::decode(
                    path,
                    format!("truncated: header declares {} {} elements, found {i}", el.count, el.name),
                ));
            };
            line_no += 1;
            let fail = |msg: String| {
                IoError::decode(path, format!("{} {i} (payload line {line_no}): {msg}", el.name))
            };
            let mut tokens = line.split_ascii_whitespace();
            let mut next = |what: &str| tokens.next().ok_or_else(|| fail(format!("no value for `{what}`")));
            let (mut p, mut n, mut uvv) = ([0.0f32; 3], [0.0f32; 3], [0.0f32; 2]);
            let mut index_found = false;
            for (k, ((name, ty), slot)) in props.iter().zip(&slots).enumerate() {
                match ty {
                    PropertyType::Scalar(s) => {
                        let v = parse_scalar(next(name)?, s).map_err(fail)?;
                        if vertex {
                            match *slot {
                                Slot::Position(c) => p[c] = v as f32,
                                Slot::Normal(c) => n[c] = v as f32,
                                Slot::Uv(c) => uvv[c] = v as f32,
                                Slot::Skip => {}
                            }
                        }
                    }
                    PropertyType::List(count_type, item_type) => {
                        let count = parse_scalar(next(name)?, count_type).map_err(fail)?;
                        if !(count >= 0.0) {
                            return Err(fail(format!("list `{name}` has a negative length")));
                        }
                        let keep = face && index_prop == Some(k);
                        if keep && matches!(item_type, ScalarType::Float | ScalarType::Double) {
                            return Err(IoError::decode(
                                path,
                                format!("face {i}: the index list is not of an integer type"),
                            ));
                        }
                        for _ in 0..count as usize {
                            let v = parse_scalar(next(name)?, item_type).map_err(fail)?;
                            if keep {
                                t.face_indices.push(v as i64);
                            }
                        }
                        index_found |= keep;
                    }
                }
            }
            if vertex {
                t.positions.push(p);
                if let Some(normals) = t.normals.as_mut() {
                    normals.push(n);
                }
                if let Some(uvs) = t.uvs.as_mut() {
                    uvs.push(uvv);
                }
            }
            if face {
                if !index_found {
                    return Err(IoError::decode(
                        path,
                        format!("face {i} has none of the properties {}", index_names.join(", ")),
                    ));
                }
                t.face_ends.push(t.face_indices.len());
            }
        }
    }
    if !header.elements.contains_key("vertex") {
        return Err(IoError::decode(path, "no `vertex` element"));
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use ply_rs_bw::ply::DefaultElement;

    use super::*;
    use crate::mesh::{ply_tables, PLY_INDEX_NAMES, PLY_UV_NAMES};

    /// Both readers on one file: ply-rs's named-property payload and this one.
    fn both(text: &str) -> (Result<PlyTables, IoError>, Result<PlyTables, IoError>) {
        let path = Path::new("test.ply");
        let parser = ply_rs_bw::parser::Parser::<DefaultElement>::new();
        let mut reader = ply_rs_bw::parser::Reader::new(std::io::Cursor::new(text.as_bytes()));
        let header = parser.read_header(&mut reader).unwrap();
        let start = reader.get_ref().position() as usize;
        let fast = read_tables(path, &header, &text.as_bytes()[start..], PLY_UV_NAMES, PLY_INDEX_NAMES);
        let slow = parser
            .read_payload(&mut reader, &header)
            .map_err(|e| IoError::decode(path, e))
            .and_then(|payload| ply_tables(path, &header, &payload));
        (fast, slow)
    }

    /// The same tables, value for value, as ply-rs's reader gives, over the layouts meshes
    /// come in: extra vertex properties (the Stanford scans' confidence and intensity),
    /// normals, either uv naming, integer and double types, quads, a per-face list that is not
    /// the index list, an element after the faces, comments and CRLF line ends.
    #[test]
    fn ascii_tables_equal_the_named_property_reader() {
        let mut rng = inlay_core::rng::Pcg32::new(4, 4);
        let mut value = |int: bool| {
            let v = rng.next_f32() * 20.0 - 10.0;
            if int {
                format!("{}", v as i32)
            } else {
                format!("{v}")
            }
        };
        let layouts = [
            ("property float x\nproperty float y\nproperty float z\nproperty float confidence\nproperty float intensity\n", 5, None),
            ("property double x\nproperty double y\nproperty double z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty float u\nproperty float v\n", 8, None),
            ("property int x\nproperty short y\nproperty float z\nproperty float s\nproperty float t\n", 5, Some(2)),
        ];
        for (k, (props, n_props, ints)) in layouts.iter().enumerate() {
            for crlf in [false, true] {
                let (nv, nf) = (40, 30);
                let mut text =
                    format!("ply\nformat ascii 1.0\ncomment layout {k}\nelement vertex {nv}\n{props}");
                text += &format!("element face {nf}\nproperty list uchar int vertex_indices\n");
                if k == 1 {
                    text += "property list uchar float texcoord\n";
                }
                text += "element edge 2\nproperty int vertex1\nproperty int vertex2\nend_header\n";
                for _ in 0..nv {
                    let vals: Vec<String> =
                        (0..*n_props).map(|p| value(ints.is_some_and(|i| p < i))).collect();
                    text += &(vals.join(" ") + " \n");
                }
                for f in 0..nf {
                    let n = 3 + f % 2;
                    let idx: Vec<String> = (0..n).map(|j| ((f * 7 + j * 3) % nv).to_string()).collect();
                    text += &format!("{n} {}", idx.join(" "));
                    if k == 1 {
                        text += " 6 0.1 0.2 0.3 0.4 0.5 0.6";
                    }
                    text += "\n";
                }
                text += "0 1\n1 2\n";
                if crlf {
                    text = text.replace('\n', "\r\n");
                }
                let (fast, slow) = both(&text);
                let (fast, slow) = (fast.unwrap(), slow.unwrap());
                assert_eq!(fast, slow, "layout {k}, crlf {crlf}");
                assert_eq!(fast.positions.len(), nv);
                assert_eq!(fast.face_ends.len(), nf);
                assert_eq!(fast.normals.is_some(), k == 1);
                assert_eq!(fast.uvs.is_some(), k != 0);
            }
        }
    }

    /// Truncation, a value of the wrong type, a missing value and an index list of floats are
    /// errors in both readers.
    #[test]
    fn malformed_ascii_payloads_are_errors_in_both_readers() {
        let head =
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n";
        let cases = [
            format!("{head}element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n"),
            format!("{head}element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 zero\n0 1 0\n3 0 1 2\n"),
            format!("{head}element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0\n0 1 0\n3 0 1 2\n"),
            format!("{head}element face 1\nproperty list uchar float vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
            format!("{head}element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n"),
        ];
        for (i, text) in cases.iter().enumerate() {
            let (fast, slow) = both(text);
            assert!(fast.is_err() && slow.is_err(), "case {i}: {fast:?} / {slow:?}");
        }
    }

    /// The Stanford bunny (ASCII, with confidence and intensity) reads the same either way.
    #[test]
    fn the_bunny_reads_the_same_either_way() {
        let Some(p) = inlay_testkit::shared::find_or_skip("data/meshes/stanford_bunny/bun_zipper.ply") else {
            return;
        };
        let text = std::fs::read_to_string(p).unwrap();
        let (fast, slow) = both(&text);
        let fast = fast.unwrap();
        assert_eq!(fast.positions.len(), 35_947);
        assert_eq!(fast.face_ends.len(), 69_451);
        assert_eq!(fast, slow.unwrap());
    }
}
