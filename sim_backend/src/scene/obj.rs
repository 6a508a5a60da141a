//! A Wavefront OBJ reader for furniture models: positions, texture coordinates, faces
//! (fan-triangulated), the material name of each face and the material libraries named. Sweet
//! Home 3D's default models name their materials with `usemtl` but ship no `.mtl` file (the
//! colours live in the home), which is why this is not `tobj`: it drops material names it cannot
//! resolve.

/// A model as its file gives it: y up, arbitrary units.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObjModel {
    /// Vertex positions.
    pub positions: Vec<[f64; 3]>,
    /// Triangles as indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
    /// Per-triangle index into `materials`, if the face had a `usemtl`.
    pub material: Vec<Option<u16>>,
    /// Material names in order of first use.
    pub materials: Vec<String>,
    /// Texture coordinates as the file gives them (`vt`: v up from the image's bottom).
    pub uvs: Vec<[f32; 2]>,
    /// Per-triangle indices into `uvs`, if every corner of the face had one.
    pub corner_uvs: Vec<Option<[u32; 3]>>,
    /// The `mtllib` files named, in order, as written (relative to the OBJ file).
    pub libraries: Vec<String>,
}

/// Parses OBJ text; an error names the 1-based line.
pub fn parse(text: &str) -> Result<ObjModel, String> {
    let mut m = ObjModel::default();
    let mut current: Option<u16> = None;
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let mut xyz = [0.0; 3];
                for v in &mut xyz {
                    *v = words
                        .next()
                        .and_then(|w| w.parse::<f64>().ok())
                        .filter(|v| v.is_finite() && v.abs() < 1e9)
                        .ok_or_else(|| {
                            format!("line {}: a vertex needs three finite numbers", n + 1)
                        })?;
                }
                m.positions.push(xyz);
            }
            Some("vt") => {
                let mut uv = [0.0f32; 2];
                for v in &mut uv {
                    *v = words
                        .next()
                        .and_then(|w| w.parse::<f32>().ok())
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| {
                            format!("line {}: a texture coordinate needs two numbers", n + 1)
                        })?;
                }
                m.uvs.push(uv);
            }
            Some("f") => {
                let corners = words
                    .map(|w| corner(w, m.positions.len(), m.uvs.len()))
                    .collect::<Option<Vec<(u32, Option<u32>)>>>()
                    .ok_or_else(|| format!("line {}: a face refers to a missing vertex", n + 1))?;
                for k in 1..corners.len().saturating_sub(1) {
                    let three = [corners[0], corners[k], corners[k + 1]];
                    m.triangles.push(three.map(|c| c.0));
                    m.corner_uvs.push(match three.map(|c| c.1) {
                        [Some(a), Some(b), Some(c)] => Some([a, b, c]),
                        _ => None,
                    });
                    m.material.push(current);
                }
            }
            Some("mtllib") => {
                let name = words.collect::<Vec<_>>().join(" ");
                if !name.is_empty() {
                    m.libraries.push(name);
                }
            }
            Some("usemtl") => {
                let name = words.collect::<Vec<_>>().join(" ");
                let at = match m.materials.iter().position(|x| *x == name) {
                    Some(i) => i,
                    None => {
                        m.materials.push(name);
                        m.materials.len() - 1
                    }
                };
                current = u16::try_from(at).ok();
            }
            _ => {}
        }
    }
    Ok(m)
}

/// The position index and texture-coordinate index of a face corner `v`, `v/vt`, `v//vn` or
/// `v/vt/vn`; `None` when the position is missing. A missing `vt` leaves the corner without one.
fn corner(word: &str, positions: usize, uvs: usize) -> Option<(u32, Option<u32>)> {
    let mut parts = word.split('/');
    let v = index(parts.next()?, positions)?;
    let vt = parts.next().and_then(|t| index(t, uvs));
    Some((v, vt))
}

/// A 1-based OBJ index (negative counts back from the end) as a 0-based one below `count`.
fn index(word: &str, count: usize) -> Option<u32> {
    let v: i64 = word.parse().ok()?;
    let i = if v < 0 { count as i64 + v } else { v - 1 };
    (0..count as i64).contains(&i).then_some(i as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quads_fan_and_materials_stick() {
        let m = parse("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl red\nf 1/1/1 2/2/2 3/3/3 4/4/4\nusemtl blue\nf -4 -3 -2\n")
            .unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
        assert_eq!(m.material, vec![Some(0), Some(0), Some(1)]);
        assert_eq!(m.materials, vec!["red", "blue"]);
        assert_eq!(m.corner_uvs, vec![None; 3], "no vt lines: no coordinates");
    }

    #[test]
    fn texture_coordinates_follow_the_corners() {
        let m = parse(
            "mtllib chair.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nf 1/1 2/2 3/3\nf 1 2 3\n",
        )
        .unwrap();
        assert_eq!(m.libraries, vec!["chair.mtl"]);
        assert_eq!(m.uvs, vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]);
        assert_eq!(m.corner_uvs, vec![Some([0, 1, 2]), None]);
        assert!(parse("vt 0 nan\n").unwrap_err().starts_with("line 1"));
    }

    #[test]
    fn bad_faces_name_the_line() {
        assert_eq!(
            parse("v 0 0 0\nf 1 2 3\n").unwrap_err(),
            "line 2: a face refers to a missing vertex"
        );
        assert!(parse("v 0 zero 0\n").unwrap_err().starts_with("line 1"));
        for bad in ["nan", "inf", "1e999"] {
            let err = parse(&format!("v 0 0 0\nv 0 {bad} 0\n")).unwrap_err();
            assert_eq!(err, "line 2: a vertex needs three finite numbers", "{bad}");
        }
    }
}
