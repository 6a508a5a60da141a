/// A colour with the name instructions call it by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NamedColour {
    /// The word an instruction uses.
    pub name: &'static str,
    /// sRGB value.
    pub rgb: [u8; 3],
}

/// Furniture colours: far enough apart that a renderer's shading never makes one look like
/// another, and none of them the walls' off-white.
pub const COLOURS: [NamedColour; 12] = [
    NamedColour {
        name: "red",
        rgb: [200, 40, 40],
    },
    NamedColour {
        name: "green",
        rgb: [40, 150, 60],
    },
    NamedColour {
        name: "blue",
        rgb: [40, 80, 200],
    },
    NamedColour {
        name: "yellow",
        rgb: [230, 200, 40],
    },
    NamedColour {
        name: "orange",
        rgb: [240, 130, 30],
    },
    NamedColour {
        name: "purple",
        rgb: [130, 60, 170],
    },
    NamedColour {
        name: "pink",
        rgb: [240, 130, 180],
    },
    NamedColour {
        name: "brown",
        rgb: [120, 75, 35],
    },
    NamedColour {
        name: "black",
        rgb: [30, 30, 30],
    },
    NamedColour {
        name: "grey",
        rgb: [125, 125, 130],
    },
    NamedColour {
        name: "teal",
        rgb: [20, 140, 140],
    },
    NamedColour {
        name: "white",
        rgb: [245, 245, 245],
    },
];

/// Walls.
pub const WALL: [u8; 3] = [215, 208, 195];
/// Ceilings.
pub const CEILING: [u8; 3] = [235, 235, 230];

/// The closest named colour to an sRGB value, for imported furniture.
pub fn nearest_name(rgb: [u8; 3]) -> &'static str {
    let d = |c: &NamedColour| {
        (0..3)
            .map(|i| (i32::from(c.rgb[i]) - i32::from(rgb[i])).pow(2))
            .sum::<i32>()
    };
    COLOURS
        .iter()
        .min_by_key(|c| d(c))
        .map_or("grey", |c| c.name)
}

/// Floor colour by room category: wood for living spaces, tiles for wet rooms.
pub fn floor_for(category: &str) -> [u8; 3] {
    match category {
        "kitchen" | "bathroom" => [190, 195, 200],
        "hall" => [165, 150, 130],
        "office" => [110, 120, 135],
        _ => [170, 125, 80],
    }
}
