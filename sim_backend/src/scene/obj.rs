//! A Wavefront OBJ reader for furniture models: positions, faces (fan-triangulated), and the
//! material name of each face. Sweet Home 3D's models name their materials with `usemtl` but
//! ship no `.mtl` file (the colours live in the home), which is why this is not `tobj`: it drops
//! material names it cannot resolve.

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
                        .ok_or_else(|| format!("line {}: a vertex needs three numbers", n + 1))?;
                }
                m.positions.push(xyz);
            }
            Some("f") => {
                let corners = words
                    .map(|w| index(w, m.positions.len()))
                    .collect::<Option<Vec<u32>>>()
                    .ok_or_else(|| format!("line {}: a face refers to a missing vertex", n + 1))?;
                for k in 1..corners.len().saturating_sub(1) {
                    m.triangles.push([corners[0], corners[k], corners[k + 1]]);
                    m.material.push(current);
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

/// The position index of a face corner `v`, `v/vt`, `v//vn` or `v/vt/vn`; negative counts back.
fn index(corner: &str, count: usize) -> Option<u32> {
    let v: i64 = corner.split('/').next()?.parse().ok()?;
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
    }

    #[test]
    fn bad_faces_name_the_line() {
        assert_eq!(
            parse("v 0 0 0\nf 1 2 3\n").unwrap_err(),
            "line 2: a face refers to a missing vertex"
        );
        assert!(parse("v 0 zero 0\n").unwrap_err().starts_with("line 1"));
    }
}
