//! `robovln scene ...` as a user runs it.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::process::Output;

use robovln_tests::robovln;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn path(dir: &tempfile::TempDir, name: &str) -> String {
    dir.path().join(name).display().to_string()
}

#[test]
fn generate_is_byte_identical_and_show_reports_rooms_and_area() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, png) = (
        path(&dir, "s7.glb"),
        path(&dir, "s7b.glb"),
        path(&dir, "s7.png"),
    );
    for out in [&a, &b] {
        let o = robovln(&["scene", "generate", "--seed", "7", "--out", out]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    assert!(
        std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
        "two runs, two files"
    );

    let o = robovln(&["scene", "show", &a, "--png", &png, "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rooms = v["rooms"].as_array().unwrap();
    assert!(rooms.len() >= 3);
    assert!(
        rooms
            .iter()
            .all(|r| !r["name"].as_str().unwrap().is_empty())
    );
    let floor: f64 = rooms.iter().map(|r| r["area_m2"].as_f64().unwrap()).sum();
    assert!(
        v["navigable_area_m2"].as_f64().unwrap() > 0.3 * floor,
        "{v}"
    );
    assert!(v["triangles"].as_u64().unwrap() > 100);
    assert_eq!(v["spawn"].as_array().unwrap().len(), 3);
    let png = std::fs::read(&png).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");

    let o = robovln(&["scene", "show", &a]);
    let table = String::from_utf8(o.stdout).unwrap();
    assert!(table.contains("navigable area") && table.contains(rooms[0]["name"].as_str().unwrap()));
}

#[test]
fn import_round_trips_a_saved_scene() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (path(&dir, "s3.glb"), path(&dir, "again.glb"));
    assert!(
        robovln(&["scene", "generate", "--seed", "3", "--out", &a])
            .status
            .success()
    );
    let o = robovln(&["scene", "import", &a, "--out", &b]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap());
}

/// Expects exit status 2 and one error line containing `needle`.
fn fails(args: &[&str], needle: &str) {
    let o = robovln(args);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    let err = stderr(&o);
    let lines: Vec<_> = err.lines().filter(|l| l.starts_with("error: ")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains(needle), "{err} lacks {needle}");
    assert!(!err.contains("panicked"));
}

#[test]
fn bad_scenes_exit_2_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = path(&dir, "out.glb");
    fails(
        &["scene", "generate", "--seed", "4294967296", "--out", &out],
        "seed 4294967296 is out of range",
    );
    fails(&["scene", "generate", "--seed", "-3", "--out", &out], "-3");

    let garbage = path(&dir, "garbage.glb");
    std::fs::write(&garbage, b"this is not a mesh").unwrap();
    fails(
        &["scene", "show", &garbage],
        &format!("{garbage}: not a glTF/GLB file"),
    );

    let empty = path(&dir, "empty.glb");
    let json = br#"{"asset":{"version":"2.0"},"scenes":[{"nodes":[]}],"scene":0}"#;
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0,
        },
        json: json.to_vec().into(),
        bin: None,
    };
    std::fs::write(&empty, glb.to_vec().unwrap()).unwrap();
    fails(
        &["scene", "show", &empty],
        &format!("{empty}: the scene has no triangles"),
    );

    fails(
        &["scene", "show", &path(&dir, "missing.glb")],
        "missing.glb: cannot read",
    );
    fails(
        &["scene", "import", &path(&dir, "plan.dwg"), "--out", &out],
        "unknown scene format",
    );
}

/// Writes a Sweet Home 3D home whose body is `body`.
fn home(dir: &tempfile::TempDir, name: &str, body: &str) -> String {
    let p = path(dir, name);
    std::fs::write(
        &p,
        format!("<?xml version='1.0'?>\n<home version='7000' name='t'>\n{body}\n</home>\n"),
    )
    .unwrap();
    p
}

#[test]
fn bad_homes_exit_2_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let malformed = path(&dir, "malformed.xml");
    std::fs::write(&malformed, "<home><wall xStart='0'").unwrap();
    fails(
        &["scene", "show", &malformed],
        &format!("{malformed}: malformed XML"),
    );

    let room = "<room name='Kitchen'><point x='0' y='0'/><point x='400' y='0'/>\
                <point x='400' y='400'/><point x='0' y='400'/></room>";
    let missing = home(
        &dir,
        "missing.xml",
        &format!(
            "{room}<pieceOfFurniture name='Chair' x='200' y='200' width='50' depth='50' height='90' model='furniture/chair.obj'/>"
        ),
    );
    fails(
        &["scene", "show", &missing],
        &format!("{missing}: furniture model \"furniture/chair.obj\" not found"),
    );

    // Walls and no room: nothing to stand on.
    let bare = home(
        &dir,
        "walls-only.xml",
        "<wall id='w1' xStart='0' yStart='0' xEnd='400' yEnd='0' height='250' thickness='10'/>\
         <wall id='w2' xStart='400' yStart='0' xEnd='400' yEnd='400' height='250' thickness='10'/>",
    );
    fails(
        &["scene", "show", &bare],
        &format!("{bare}: no navigable floor"),
    );
    let out = path(&dir, "out.glb");
    fails(
        &["scene", "import", &bare, "--out", &out],
        &format!("{bare}: no navigable floor"),
    );
    assert!(
        !std::path::Path::new(&out).exists(),
        "a failed import wrote {out}"
    );
}

#[test]
fn bench_sim_times_the_step_against_the_exact_collision_baseline() {
    let dir = tempfile::tempdir().unwrap();
    let scene = path(&dir, "s5.glb");
    assert!(
        robovln(&["scene", "generate", "--seed", "5", "--out", &scene])
            .status
            .success()
    );
    let o = robovln(&[
        "bench",
        "sim",
        &scene,
        "--steps",
        "500",
        "--loop-episodes",
        "0",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let row = &v["scenes"][0];
    assert_eq!(row["scene"], scene.as_str());
    assert_eq!(row["step"]["count"], 500);
    for key in [
        "step",
        "oracle",
        "physics",
        "collision_query",
        "collision_query_exact_only",
    ] {
        let p = &row[key];
        let (p50, p99, max) = (
            p["p50_us"].as_f64().unwrap(),
            p["p99_us"].as_f64().unwrap(),
            p["max_us"].as_f64().unwrap(),
        );
        assert!(0.0 <= p50 && p50 <= p99 && p99 <= max, "{key}: {p}");
    }
    assert!(row["triangles"].as_u64().unwrap() > 100);
    assert!(row["navgrid_build_ms"].as_f64().unwrap() > 0.0);
    assert!(row["goals_attempted"].as_u64().unwrap() >= 1);

    fails(&["bench", "sim", &scene, "--steps", "5"], "--steps");
}

#[test]
fn a_textured_glb_shows_and_an_unreadable_texture_exits_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let fixture =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/textured_room.glb");
    let saved = path(&dir, "room.glb");
    let o = robovln(&[
        "scene",
        "import",
        fixture.to_str().unwrap(),
        "--out",
        &saved,
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let back = gltf::Gltf::open(&saved).unwrap();
    assert_eq!(
        back.images().count(),
        2,
        "the saved scene keeps both textures"
    );
    let o = robovln(&["scene", "show", &saved, "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["textures"], 2);
    // Walls (40 m²) and floor (16 m²) are textured, the ceiling (16 m²) is not.
    let share = v["textured_area_share"].as_f64().unwrap();
    assert!((share - 56.0 / 72.0).abs() < 0.01, "{share}");

    // HM3D's textures are KTX2 under KHR_texture_basisu, which robovln cannot read.
    let bytes = std::fs::read(&fixture).unwrap();
    let mut glb = gltf::binary::Glb::from_slice(&bytes).unwrap();
    let mut json: serde_json::Value = serde_json::from_slice(&glb.json).unwrap();
    json["extensionsUsed"] = serde_json::json!(["KHR_texture_basisu"]);
    json["extensionsRequired"] = serde_json::json!(["KHR_texture_basisu"]);
    let json = serde_json::to_vec(&json).unwrap();
    glb.json = json.into();
    glb.header.length = 0;
    let hm3d = path(&dir, "hm3d.basis.glb");
    std::fs::write(&hm3d, glb.to_vec().unwrap()).unwrap();
    let o = robovln(&["scene", "show", &hm3d]);
    robovln_tests::assert_refused(&o, &["hm3d.basis.glb", "KHR_texture_basisu"]);
}

/// A unit box as an OBJ, y up: eight corners and twelve triangles.
const BOX_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
                       f 1 2 3\nf 1 3 4\nf 5 7 6\nf 5 8 7\nf 1 5 6\nf 1 6 2\n\
                       f 4 3 7\nf 4 7 8\nf 1 4 8\nf 1 8 5\nf 2 6 7\nf 2 7 3\n";

/// A two-room home with a table in the kitchen: enough for every figure of `scene stats`.
fn two_room_home(dir: &tempfile::TempDir) -> String {
    std::fs::write(dir.path().join("box.obj"), BOX_OBJ).unwrap();
    home(
        dir,
        "two-rooms.xml",
        "<room name='Kitchen'><point x='0' y='0'/><point x='400' y='0'/>\
         <point x='400' y='400'/><point x='0' y='400'/></room>\
         <room name='Living room'><point x='400' y='0'/><point x='900' y='0'/>\
         <point x='900' y='400'/><point x='400' y='400'/></room>\
         <wall id='w1' xStart='0' yStart='0' xEnd='900' yEnd='0' height='250' thickness='10'/>\
         <wall id='w2' xStart='900' yStart='0' xEnd='900' yEnd='400' height='250' thickness='10'/>\
         <wall id='w3' xStart='900' yStart='400' xEnd='0' yEnd='400' height='250' thickness='10'/>\
         <wall id='w4' xStart='0' yStart='400' xEnd='0' yEnd='0' height='250' thickness='10'/>\
         <pieceOfFurniture name='Table' x='200' y='200' width='120' depth='80' height='75' \
         model='box.obj'/>",
    )
}

#[test]
fn scene_stats_compares_the_procedural_houses_with_the_homes() {
    let dir = tempfile::tempdir().unwrap();
    two_room_home(&dir);
    let homes = dir.path().display().to_string();
    let png = path(&dir, "stats.png");
    let o = robovln(&[
        "scene",
        "stats",
        "--procedural",
        "3",
        "--homes",
        &homes,
        "--json",
        "--png",
        &png,
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let sets = v["sets"].as_array().unwrap();
    assert_eq!(sets.len(), 2);
    assert_eq!(
        (sets[0]["scenes"].as_u64(), sets[1]["scenes"].as_u64()),
        (Some(3), Some(1))
    );
    let matched: Vec<&str> = v["matched"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["figure"].as_str().unwrap())
        .collect();
    assert_eq!(
        matched,
        ["room area", "furniture per m2", "narrowest passage"]
    );
    assert_eq!(&std::fs::read(&png).unwrap()[..8], b"\x89PNG\r\n\x1a\n");

    let o = robovln(&["scene", "stats", "--procedural", "2", "--homes", &homes]);
    let table = String::from_utf8(o.stdout).unwrap();
    assert!(
        table.contains("room area") && table.contains("homes (1 scenes)"),
        "{table}"
    );

    let empty = tempfile::tempdir().unwrap();
    let empty = empty.path().display().to_string();
    fails(
        &["scene", "stats", "--procedural", "1", "--homes", &empty],
        &format!("{empty}: no Sweet Home 3D homes"),
    );
}

/// Writes a one-entry default catalog under `root`: a textured stool, or (`mesh` false) an
/// entry without a model.
fn catalog_tree(root: &std::path::Path, mesh: bool) {
    let props = root.join(robovln_sim::scene::catalog::DEFAULT_CATALOG);
    std::fs::create_dir_all(props.parent().unwrap()).unwrap();
    std::fs::create_dir_all(root.join("models")).unwrap();
    let model = if mesh {
        "model#1=/models/stool.obj\n"
    } else {
        ""
    };
    std::fs::write(
        &props,
        format!("id#1=t#stool\nname#1=Stool\ncategory#1=Kitchen\n{model}width#1=40\ndepth#1=40\nheight#1=60\n"),
    )
    .unwrap();
    std::fs::write(
        root.join("models/stool.obj"),
        "mtllib stool.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl wood\nf 1/1 2/2 3/3\nusemtl legs\nf 2 4 3\n",
    )
    .unwrap();
    std::fs::write(
        root.join("models/stool.mtl"),
        "newmtl wood\nmap_Kd wood.png\nnewmtl legs\nKd 0.2 0.2 0.2\n",
    )
    .unwrap();
    let mut texture = Vec::new();
    let mut enc = png::Encoder::new(&mut texture, 1, 1);
    enc.set_color(png::ColorType::Rgb);
    enc.write_header()
        .unwrap()
        .write_image_data(&[150, 100, 50])
        .unwrap();
    std::fs::write(root.join("models/wood.png"), texture).unwrap();
}

#[test]
fn scene_catalog_lists_models_per_category_and_refuses_an_entry_without_a_mesh() {
    let dir = tempfile::tempdir().unwrap();
    catalog_tree(dir.path(), true);
    let root = dir.path().display().to_string();
    let o = robovln(&["scene", "catalog", "--dir", &root, "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["categories"]["Kitchen"]["models"], 1);
    assert_eq!(v["categories"]["Kitchen"]["textured_models"], 1);
    let stool = &v["models"][0];
    assert_eq!(
        (stool["name"].as_str(), stool["triangles"].as_u64()),
        (Some("Stool"), Some(2))
    );
    assert_eq!(stool["textured_triangles"], 1);
    assert_eq!(stool["size_m"][2], 0.6);

    // A texture the files do not hold is shown in its colour, as Sweet Home 3D does; one
    // that is there but corrupt is refused.
    std::fs::remove_file(dir.path().join("models/wood.png")).unwrap();
    let o = robovln(&["scene", "catalog", "--dir", &root, "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["models"][0]["textured_triangles"], 0);
    assert!(
        v["models"][0]["notes"][0]
            .as_str()
            .unwrap()
            .contains("wood.png")
    );
    std::fs::write(
        dir.path().join("models/wood.png"),
        b"\x89PNG\r\n\x1a\n truncated",
    )
    .unwrap();
    fails(
        &["scene", "catalog", "--dir", &root],
        "entry #1 \"Stool\": models/wood.png",
    );
    catalog_tree(dir.path(), false);
    fails(
        &["scene", "catalog", "--dir", &root],
        "entry #1 \"Stool\": no model#1: a catalog entry needs a mesh",
    );
    let empty = tempfile::tempdir().unwrap();
    fails(
        &[
            "scene",
            "catalog",
            "--dir",
            &empty.path().display().to_string(),
        ],
        "no furniture catalog here",
    );
}
