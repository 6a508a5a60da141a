//! `robovln scene show --view`: first-person images from both renderers, and what happens when
//! wgpu has no adapter.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::process::Command;

use robovln_tests::{assets_dir, robovln, robovln_bin};

fn decode(path: &str) -> (png::OutputInfo, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info, buf)
}

#[test]
fn both_renderers_write_the_same_view_from_the_same_pose() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    let scene = p("s7.glb");
    assert!(
        robovln(&["scene", "generate", "--seed", "7", "--out", &scene])
            .status
            .success()
    );
    let mut images = Vec::new();
    for r in ["cpu", "wgpu"] {
        let (rgb, depth) = (p(&format!("{r}.png")), p(&format!("{r}-depth.png")));
        let o = robovln(&[
            "scene",
            "show",
            &scene,
            "--view",
            "1.4,2.4,0.6",
            "--rgb",
            &rgb,
            "--depth",
            &depth,
            "--renderer",
            r,
            "--size",
            "160x120",
        ]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{r}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let log = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(
            log.contains("renderer chosen") && log.contains(&format!("\"{r}\"")),
            "{log}"
        );
        let (ci, colour) = decode(&rgb);
        let (di, mm) = decode(&depth);
        assert_eq!(
            (ci.width, ci.height, ci.color_type, ci.bit_depth),
            (160, 120, png::ColorType::Rgb, png::BitDepth::Eight)
        );
        assert_eq!(
            (di.width, di.height, di.color_type, di.bit_depth),
            (160, 120, png::ColorType::Grayscale, png::BitDepth::Sixteen)
        );
        images.push((colour, mm));
    }
    let (a, b) = (&images[0], &images[1]);
    let px = 160 * 120;
    let same_colour = (0..px)
        .filter(|i| a.0[i * 3..i * 3 + 3] == b.0[i * 3..i * 3 + 3])
        .count();
    let mm = |v: &[u8], i: usize| i32::from(u16::from_be_bytes([v[i * 2], v[i * 2 + 1]]));
    let same_depth = (0..px)
        .filter(|&i| (mm(&a.1, i) - mm(&b.1, i)).abs() <= 10)
        .count();
    assert!(
        same_colour * 100 >= px * 99,
        "colour agrees on {same_colour} of {px} pixels"
    );
    assert!(
        same_depth * 1000 >= px * 995,
        "depth agrees on {same_depth} of {px} pixels"
    );
    // Indoors, depth is metres, not the 10 m of nothing hit, almost everywhere.
    let near = (0..px).filter(|&i| mm(&a.1, i) < 10_000).count();
    assert!(near * 10 > px * 9, "{near} of {px} pixels hit something");
}

#[test]
fn wgpu_without_an_adapter_is_bad_input_and_auto_falls_back_to_the_cpu() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    let scene = p("s3.glb");
    assert!(
        robovln(&["scene", "generate", "--seed", "3", "--out", &scene])
            .status
            .success()
    );
    // No Vulkan driver to load, and wgpu restricted to Vulkan: no adapter at all.
    let run = |renderer: &str| {
        Command::new(robovln_bin())
            .args([
                "scene",
                "show",
                &scene,
                "--view",
                "1,1,0",
                "--rgb",
                &p("v.png"),
                "--renderer",
                renderer,
            ])
            .env("WGPU_BACKEND", "vulkan")
            .env("VK_ICD_FILENAMES", "/nonexistent.json")
            .env("VK_DRIVER_FILES", "/nonexistent.json")
            .output()
            .unwrap()
    };
    let o = run("wgpu");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let line = err.lines().find(|l| l.starts_with("error: ")).unwrap();
    assert!(
        line.contains("sensor.renderer = wgpu: no adapter")
            && line.contains("sensor.renderer = cpu"),
        "{line}"
    );
    assert!(!err.contains("panicked"), "{err}");

    let o = run("auto");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains("\"cpu\"") && err.contains("wgpu is unavailable"),
        "{err}"
    );
    assert!(std::path::Path::new(&p("v.png")).exists());
}

#[test]
fn bench_render_reports_every_renderer_size_and_the_parity() {
    let assets = format!("run.assets_dir={}", assets_dir().display());
    let o = robovln(&["bench", "render", "--json", "--set", &assets]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["habitat_sim_fps_128"], 2050.0);
    let scenes = v["scenes"].as_array().unwrap();
    // The procedural apartment, the home nearest 30k triangles and the largest home.
    assert_eq!(scenes.len(), 3, "{v}");
    assert!(
        scenes[2]["triangles"].as_u64().unwrap() > 200_000,
        "{}",
        scenes[2]
    );
    for scene in scenes {
        let rows = scene["renderers"].as_array().unwrap();
        for size in [64, 128, 256] {
            for backend in ["cpu", "wgpu"] {
                let row = rows
                    .iter()
                    .find(|r| r["size"] == size && r["backend"] == backend)
                    .unwrap_or_else(|| panic!("no {backend} at {size} in {scene}"));
                assert!(row["fps"].as_f64().unwrap() > 0.0, "{row}");
                assert!(!row["device"].as_str().unwrap().is_empty(), "{row}");
                assert_eq!(row["vs_habitat_sim_128"].is_number(), size == 128, "{row}");
            }
        }
        let parity = &scene["parity"];
        assert!(
            parity["depth_within_1cm"].as_f64().unwrap() >= 0.995,
            "{parity}"
        );
        assert!(
            parity["colour_identical"].as_f64().unwrap() >= 0.99,
            "{parity}"
        );
    }
}
