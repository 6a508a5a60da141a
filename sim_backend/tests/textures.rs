//! Textured glTF in and out: the fixture trimesh wrote, external and embedded images, the
//! sampler's modes, and the refusals that name the file and the reason.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::{Path, PathBuf};

use base64::Engine as _;
use robovln_sim::SimError;
use robovln_sim::scene::{Filter, NO_TEXTURE, Wrap, glb};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/textured_room.glb")
}

/// A PNG of `w × h` RGB texels.
fn png(w: u32, h: u32, rgb: &[u8]) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut enc = png::Encoder::new(&mut bytes, w, h);
    enc.set_color(png::ColorType::Rgb);
    let mut writer = enc.write_header().unwrap();
    writer.write_image_data(rgb).unwrap();
    drop(writer);
    bytes
}

/// A glTF (JSON) of one textured triangle, y up, its buffer a data: URI; `image` is the
/// image's JSON object and `root_extra` is merged into the root.
fn one_triangle(image: serde_json::Value, root_extra: serde_json::Value) -> String {
    let mut bin = Vec::new();
    for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0] {
        bin.extend_from_slice(&v.to_le_bytes());
    }
    for v in [0.0f32, 0.0, 1.0, 0.0, 0.0, 1.0] {
        bin.extend_from_slice(&v.to_le_bytes());
    }
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    let mut root = serde_json::json!({
        "asset": {"version": "2.0", "generator": "hand"},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.5, 1.0, 1.0, 1.0],
                        "baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0, "sampler": 0}],
        "samplers": [{"magFilter": 9728, "wrapS": 33071, "wrapT": 33648}],
        "images": [image],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
             "min": [0.0, 0.0, -1.0], "max": [1.0, 0.0, 0.0]},
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"}
        ],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                        {"buffer": 0, "byteOffset": 36, "byteLength": 24}],
        "buffers": [{"byteLength": 60, "uri": uri}]
    });
    for (k, v) in root_extra.as_object().unwrap() {
        root[k] = v.clone();
    }
    root.to_string()
}

#[test]
fn the_fixture_imports_with_its_png_and_jpeg_textures() {
    let scene = glb::load(&fixture()).unwrap();
    let mesh = &scene.mesh;
    assert_eq!(mesh.triangles.len(), 12);
    assert_eq!(mesh.textures.len(), 2, "{:?}", mesh.textures);
    let (stripes, checker) = (&mesh.textures[0], &mesh.textures[1]);
    assert_eq!((stripes.width, stripes.height), (8, 4));
    assert_eq!((checker.width, checker.height), (64, 64));
    // No sampler in the file: glTF's defaults.
    assert_eq!(stripes.wrap, [Wrap::Repeat; 2]);
    assert_eq!(stripes.filter, Filter::Linear);
    // The PNG's first stripe is red, its second blue; the JPEG's top left is yellow.
    assert_eq!(&stripes.rgba[..3], &[220, 30, 30]);
    assert_eq!(&stripes.rgba[4..7], &[30, 60, 220]);
    let yellow = &checker.rgba[..3];
    assert!(
        yellow[0] > 200 && yellow[1] > 180 && yellow[2] < 90,
        "{yellow:?}"
    );
    let textured = |k: u32| mesh.texture_ids.iter().filter(|&&t| t == k).count();
    assert_eq!((textured(0), textured(1), textured(NO_TEXTURE)), (8, 2, 2));
    // The walls' u runs 0..2 along them.
    let wall_u = mesh.uvs[0].iter().map(|uv| uv[0]).fold(0.0, f32::max);
    assert_eq!(wall_u, 2.0);
    // The ceiling's grey factor is its colour; the textured faces' factor is white.
    let ceiling = mesh
        .texture_ids
        .iter()
        .position(|&t| t == NO_TEXTURE)
        .unwrap();
    assert_eq!(mesh.colours[ceiling], [160; 3]);
    assert_eq!(mesh.colours[0], [255; 3]);
}

#[test]
fn a_textured_scene_saves_and_reads_back_the_same() {
    let scene = glb::load(&fixture()).unwrap();
    let bytes = glb::to_bytes(&scene);
    let back = glb::from_bytes(&bytes, Path::new("back.glb")).unwrap();
    assert!(back.mesh.textures == scene.mesh.textures, "textures differ");
    assert_eq!(back.mesh.triangles.len(), scene.mesh.triangles.len());
    // Saved again, the same bytes; the texture a triangle shows and its coordinates survive.
    assert!(glb::to_bytes(&back) == bytes);
    let key = |m: &robovln_sim::scene::Mesh| {
        let mut v: Vec<_> = (0..m.triangles.len())
            .map(|i| {
                let c = m.corners(i).map(|p| [p.x, p.y, p.z]);
                format!(
                    "{c:?} {:?} {} {:?}",
                    m.uvs[i], m.texture_ids[i], m.colours[i]
                )
            })
            .collect();
        v.sort();
        v
    };
    assert_eq!(key(&back.mesh), key(&scene.mesh));
    // Any glTF reader sees the textures: the gltf crate finds two images and a sampler each.
    let doc = gltf::Gltf::from_slice(&bytes).unwrap();
    assert_eq!(doc.images().count(), 2);
    assert_eq!(doc.textures().count(), 2);
}

#[test]
fn external_and_embedded_images_read_with_the_sampler_modes() {
    let dir = tempfile::tempdir().unwrap();
    let image = png(2, 1, &[10, 20, 30, 200, 100, 50]);
    std::fs::write(dir.path().join("my texture.png"), &image).unwrap();
    let external = dir.path().join("external.gltf");
    std::fs::write(
        &external,
        one_triangle(
            serde_json::json!({"uri": "my%20texture.png"}),
            serde_json::json!({}),
        ),
    )
    .unwrap();
    let embedded = dir.path().join("embedded.gltf");
    let data = format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&image)
    );
    std::fs::write(
        &embedded,
        one_triangle(serde_json::json!({"uri": data}), serde_json::json!({})),
    )
    .unwrap();
    for path in [&external, &embedded] {
        let scene = glb::load(path).unwrap();
        let t = &scene.mesh.textures[0];
        assert_eq!(t.rgba, vec![10, 20, 30, 255, 200, 100, 50, 255]);
        assert_eq!(t.wrap, [Wrap::ClampToEdge, Wrap::MirroredRepeat]);
        assert_eq!(t.filter, Filter::Nearest);
        // baseColorFactor (0.5, 1, 1) is the triangle's colour, which the texels multiply.
        assert_eq!(scene.mesh.colours[0], [128, 255, 255]);
        assert_eq!(scene.mesh.uvs[0], [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
    }
}

fn refused(path: &Path) -> String {
    let err = glb::load(path).unwrap_err();
    assert!(
        matches!(err, SimError::Format { .. } | SimError::Io { .. }),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(
        text.contains(&path.display().to_string()) || text.contains("missing.png"),
        "{text}"
    );
    text
}

#[test]
fn missing_corrupt_and_unreadable_textures_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, image: serde_json::Value, extra: serde_json::Value| {
        let path = dir.path().join(name);
        std::fs::write(&path, one_triangle(image, extra)).unwrap();
        path
    };
    let missing = write(
        "missing.gltf",
        serde_json::json!({"uri": "missing.png"}),
        serde_json::json!({}),
    );
    let text = refused(&missing);
    assert!(
        text.contains("missing.png") && text.contains("cannot read the texture image"),
        "{text}"
    );

    std::fs::write(dir.path().join("bad.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
    let corrupt = write(
        "corrupt.gltf",
        serde_json::json!({"uri": "bad.png"}),
        serde_json::json!({}),
    );
    let text = refused(&corrupt);
    assert!(
        text.contains("bad.png") && text.contains("corrupt"),
        "{text}"
    );

    let basisu = write(
        "hm3d.gltf",
        serde_json::json!({"uri": "x.ktx2", "mimeType": "image/ktx2"}),
        serde_json::json!({"extensionsUsed": ["KHR_texture_basisu"],
                           "extensionsRequired": ["KHR_texture_basisu"]}),
    );
    let text = refused(&basisu);
    assert!(
        text.contains("hm3d.gltf") && text.contains("KHR_texture_basisu"),
        "{text}"
    );

    // Used but not required, with the texture's only image in the extension (no source).
    let path = dir.path().join("basisu-only.gltf");
    let mut root: serde_json::Value = serde_json::from_str(&one_triangle(
        serde_json::json!({"uri": "x.ktx2", "mimeType": "image/ktx2"}),
        serde_json::json!({"extensionsUsed": ["KHR_texture_basisu"]}),
    ))
    .unwrap();
    root["textures"] = serde_json::json!([{"extensions": {"KHR_texture_basisu": {"source": 0}}}]);
    std::fs::write(&path, root.to_string()).unwrap();
    let text = refused(&path);
    assert!(
        text.contains("KHR_texture_basisu") && text.contains("texture 0"),
        "{text}"
    );

    let no_uvs = dir.path().join("no-uvs.gltf");
    let mut root: serde_json::Value = serde_json::from_str(&one_triangle(
        serde_json::json!({"uri": "missing.png"}),
        serde_json::json!({}),
    ))
    .unwrap();
    root["meshes"][0]["primitives"][0]["attributes"] = serde_json::json!({"POSITION": 0});
    std::fs::write(&no_uvs, root.to_string()).unwrap();
    let text = refused(&no_uvs);
    assert!(text.contains("TEXCOORD_0"), "{text}");
}
