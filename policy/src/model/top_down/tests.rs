use super::*;

const SIDE: usize = 64;
const CAMERA: MapSpec = MapSpec {
    hfov_deg: 90.0,
    height_m: 1.25,
    floor_colour: false,
};
const FLOOR_RGB: [u8; 3] = [90, 60, 30];
/// The wall's distance ahead of the first pose [m], clear of a memory cell's edge.
const WALL_M: f64 = 2.1;
const WALL_RGB: [u8; 3] = [200, 0, 0];

/// A frame from the origin facing +x: a floor, and a red wall across the view `WALL_M`
/// ahead (depth is along the optical axis, so the whole wall reads `WALL_M`).
fn wall_frame() -> (Vec<u8>, Vec<f64>) {
    let f = SIDE as f64 / 2.0;
    let mut rgb = vec![0u8; SIDE * SIDE * 3];
    let mut depth = vec![0.0; SIDE * SIDE];
    for v in 0..SIDE {
        let down = (v as f64 + 0.5 - f) / f;
        let floor = if down > 0.0 {
            CAMERA.height_m / down
        } else {
            f64::INFINITY
        };
        for u in 0..SIDE {
            let px = v * SIDE + u;
            if floor < WALL_M {
                depth[px] = floor;
                rgb[px * 3..px * 3 + 3].copy_from_slice(&FLOOR_RGB);
            } else {
                depth[px] = WALL_M;
                rgb[px * 3..px * 3 + 3].copy_from_slice(&WALL_RGB);
            }
        }
    }
    (rgb, depth)
}

fn cell(grid: &[f32], row: usize, col: usize) -> &[f32] {
    &grid[(row * MAP_SIDE + col) * MAP_CHANNELS..][..MAP_CHANNELS]
}

fn seen_map() -> TopDownMap {
    seen_map_of(CAMERA)
}

fn seen_map_of(spec: MapSpec) -> TopDownMap {
    let (rgb, depth) = wall_frame();
    let mut map = TopDownMap::new(spec);
    map.observe([0.0, 0.0, 0.0], &rgb, |i| depth[i], SIDE, SIDE);
    map
}

#[test]
fn the_wall_ahead_reads_as_a_red_obstacle_and_the_floor_before_it_as_free() {
    let map = seen_map();
    let mut grid = vec![0.0; MAP_CELLS * MAP_CHANNELS];
    map.egocentric([0.0, 0.0, 0.0], &mut grid);
    // Row 1 spans 2.0–2.5 m ahead, where the wall stands; columns 5 and 6 straddle the axis.
    for col in [4, 5, 6, 7] {
        let c = cell(&grid, 1, col);
        assert!(c[0] > 0.9, "seen: {c:?}");
        assert!(c[1] > 0.5, "mostly obstacle: {c:?}");
        assert!(
            (c[2] - 200.0 / 255.0).abs() < 1e-5 && c[3] == 0.0 && c[4] == 0.0,
            "{c:?}"
        );
    }
    // Row 3 spans 1.0–1.5 m ahead: the nearest floor the camera sees, free.
    let floor = cell(&grid, 3, 5);
    assert!(
        floor[0] > 0.5 && floor[1] == 0.0 && floor[2] == 0.0,
        "{floor:?}"
    );
    // Behind the robot nothing was seen; its own cell was visited.
    assert!(cell(&grid, 9, 5).iter().all(|&v| v == 0.0));
    // The robot stands at the corner of the four middle cells; its memory cell, 0–0.25 m
    // ahead and left, falls in the one ahead and left.
    assert_eq!(cell(&grid, 5, 5)[5], 1.0);
    assert_eq!(cell(&grid, 3, 5)[5], 0.0);
    // Past the wall's end, beyond the 90° view, nothing.
    assert_eq!(cell(&grid, 1, 0)[0], 0.0);
}

#[test]
fn turned_left_the_wall_stays_where_it_was_and_reads_on_the_right() {
    let map = seen_map();
    let mut grid = vec![0.0; MAP_CELLS * MAP_CHANNELS];
    map.egocentric([0.0, 0.0, std::f64::consts::FRAC_PI_2], &mut grid);
    // Column 10 spans 2.0–2.5 m to the right.
    for row in [4, 5, 6, 7] {
        let c = cell(&grid, row, 10);
        assert!(c[1] > 0.5, "row {row}: {c:?}");
        assert!((c[2] - 200.0 / 255.0).abs() < 1e-5, "row {row}: {c:?}");
    }
    // Ahead now is what was to the left: unseen.
    assert!(cell(&grid, 1, 5).iter().all(|&v| v == 0.0));
    // A metre back from the start, facing +x: the floor seen now lies 2.3–3.1 m ahead, in
    // row 0, and the wall past the grid's 3 m edge reads nowhere.
    map.egocentric([-1.0, 0.0, 0.0], &mut grid);
    let far = cell(&grid, 0, 5);
    assert!(far[0] > 0.5 && far[1] == 0.0, "{far:?}");
    assert!(grid.chunks(MAP_CHANNELS).all(|c| c[1] == 0.0));
}

#[test]
fn reset_forgets_the_episode() {
    let mut map = seen_map();
    map.reset();
    let mut grid = vec![1.0; MAP_CELLS * MAP_CHANNELS];
    map.egocentric([0.0, 0.0, 0.0], &mut grid);
    assert!(grid.iter().all(|&v| v == 0.0));
    // Far hits and the ceiling are left out: a frame of nothing but 9 m depth adds nothing.
    let (rgb, _) = wall_frame();
    map.observe([0.0, 0.0, 0.0], &rgb, |_| 9.0, SIDE, SIDE);
    map.egocentric([0.0, 0.0, 0.0], &mut grid);
    let seen: f32 = grid.chunks(MAP_CHANNELS).map(|c| c[0]).sum();
    assert_eq!(seen, 0.0);
    assert_eq!(cell(&grid, 5, 5)[5], 1.0, "only the robot's own cell");
}

#[test]
fn with_the_floor_colour_the_floor_reads_its_colour_and_the_rest_reads_as_before() {
    let spec = MapSpec {
        floor_colour: true,
        ..CAMERA
    };
    assert_eq!((CAMERA.channels(), spec.channels()), (6, 9));
    let mut plain = vec![0.0; MAP_CELLS * MAP_CHANNELS];
    seen_map().egocentric([0.0, 0.0, 0.0], &mut plain);
    let mut coloured = vec![0.0; MAP_CELLS * spec.channels()];
    let mut map = seen_map_of(spec);
    map.egocentric([0.0, 0.0, 0.0], &mut coloured);
    for (old, new) in plain
        .chunks(MAP_CHANNELS)
        .zip(coloured.chunks(spec.channels()))
    {
        assert_eq!(
            old,
            &new[..MAP_CHANNELS],
            "the first six values are unchanged"
        );
    }
    // Row 3 is floor only: its mean colour is the floor's.
    let floor = &coloured[(3 * MAP_SIDE + 5) * 9..][..9];
    for (value, want) in floor[6..].iter().zip(FLOOR_RGB) {
        assert!((value - f32::from(want) / 255.0).abs() < 1e-5, "{floor:?}");
    }
    // Behind the robot, unseen: no colour; after a reset, none anywhere.
    assert!(
        coloured[(9 * MAP_SIDE + 5) * 9..][..9]
            .iter()
            .all(|&v| v == 0.0)
    );
    map.reset();
    map.egocentric([0.0, 0.0, 0.0], &mut coloured);
    assert!(coloured.chunks(9).all(|c| c[6..] == [0.0; 3]));
}
