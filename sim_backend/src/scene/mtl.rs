//! A Wavefront MTL reader for the furniture catalogs' models: each material's diffuse colour
//! (`Kd`) and diffuse texture (`map_Kd`), the two things the renderers draw.

/// One `newmtl` block.
#[derive(Debug, Clone, PartialEq)]
pub struct MtlMaterial {
    /// Its name, as `usemtl` refers to it.
    pub name: String,
    /// Diffuse colour, 0–1, if given.
    pub diffuse: Option<[f64; 3]>,
    /// The diffuse texture's path as written (relative to the MTL file), if any.
    pub texture: Option<String>,
}

/// Parses MTL text; an error names the 1-based line.
pub fn parse(text: &str) -> Result<Vec<MtlMaterial>, String> {
    let mut out: Vec<MtlMaterial> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let Some(key) = words.next() else { continue };
        if key == "newmtl" {
            out.push(MtlMaterial {
                name: words.collect::<Vec<_>>().join(" "),
                diffuse: None,
                texture: None,
            });
            continue;
        }
        let Some(current) = out.last_mut() else {
            continue;
        };
        match key {
            "Kd" => {
                let mut rgb = [0.0; 3];
                for v in &mut rgb {
                    *v = words
                        .next()
                        .and_then(|w| w.parse::<f64>().ok())
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| format!("line {}: Kd needs three numbers", n + 1))?;
                }
                current.diffuse = Some(rgb.map(|v| v.clamp(0.0, 1.0)));
            }
            "map_Kd" => current.texture = texture_path(words.collect()),
            _ => {}
        }
    }
    Ok(out)
}

/// The file of a `map_Kd` line: what follows its options (`-o u v w`, `-s ...`, `-bm x`, ...).
fn texture_path(words: Vec<&str>) -> Option<String> {
    let mut rest = words.as_slice();
    while rest.first().is_some_and(|w| w.starts_with('-')) {
        // An option's arguments are the numbers (or on/off) after it.
        let args = rest[1..]
            .iter()
            .take_while(|w| w.parse::<f64>().is_ok() || **w == "on" || **w == "off")
            .count();
        rest = &rest[1 + args..];
    }
    (!rest.is_empty()).then(|| rest.join(" "))
}

/// A byte colour from an MTL diffuse colour, scaled as glTF's `baseColorFactor` is: Sweet Home
/// 3D writes `Kd` as its 0–255 colour over 255.
pub fn colour_bytes(diffuse: [f64; 3]) -> [u8; 3] {
    diffuse.map(|c| (c * 255.0).round().clamp(0.0, 255.0) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_and_textures_per_material() {
        let m = parse(
            "# a chair\nnewmtl wood\nKd 0.5 0.25 0.1\nmap_Kd -s 1 1 1 textures/oak wood.jpg\n\nnewmtl metal\nKd 2 0.5 -1\n",
        )
        .unwrap();
        assert_eq!(m.len(), 2);
        assert_eq!(m[0].name, "wood");
        assert_eq!(m[0].diffuse, Some([0.5, 0.25, 0.1]));
        assert_eq!(m[0].texture.as_deref(), Some("textures/oak wood.jpg"));
        assert_eq!(m[1].diffuse, Some([1.0, 0.5, 0.0]), "clamped to 0–1");
        assert_eq!(m[1].texture, None);
    }

    #[test]
    fn a_bad_colour_names_the_line() {
        assert_eq!(
            parse("newmtl a\nKd 1 x 1\n").unwrap_err(),
            "line 2: Kd needs three numbers"
        );
    }

    #[test]
    fn colours_scale_to_bytes() {
        assert_eq!(colour_bytes([0.0, 1.0, 0.5]), [0, 255, 128]);
    }
}
