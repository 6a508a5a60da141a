//! Episodes: a scene, a start pose, a goal, a reference path and an instruction, generated over
//! a scene's room graph and read and written in the VLN-CE / Robo-VLN format.

pub mod generate;
pub mod instruction;
pub mod route;
pub mod vlnce;
pub mod vocab;

use nalgebra::{Point2, Point3};

use crate::scene::habitat;

/// One navigation task. Positions are in the world frame (z up); the file format converts.
/// The start heading is kept as the file's quaternion, so a file read and written again is
/// unchanged to the bit.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// Unique within its split.
    pub episode_id: u64,
    /// The path the instruction describes; one instruction per path here.
    pub trajectory_id: u64,
    /// The scene's file, relative to the dataset's scene directory.
    pub scene_id: String,
    /// Start position [m].
    pub start_position: Point3<f64>,
    /// Start heading as a Habitat quaternion `[x, y, z, w]` (y up).
    pub start_rotation: [f64; 4],
    /// Goal position [m].
    pub goal_position: Point3<f64>,
    /// Success radius around the goal [m].
    pub goal_radius: f64,
    /// Waypoints from start to goal, both included [m].
    pub reference_path: Vec<Point3<f64>>,
    /// The instruction as written.
    pub instruction_text: String,
    /// The instruction as vocabulary indices, padded as VLN-CE pads them.
    pub instruction_tokens: Vec<u32>,
    /// Geodesic start-to-goal distance [m].
    pub geodesic_distance: f64,
}

impl Episode {
    /// The start heading, counter-clockwise from +x [rad].
    pub fn start_yaw(&self) -> f64 {
        habitat::quaternion_to_yaw(self.start_rotation)
    }

    /// The start on the floor plane.
    pub fn start_xy(&self) -> Point2<f64> {
        self.start_position.xy()
    }

    /// The goal on the floor plane.
    pub fn goal_xy(&self) -> Point2<f64> {
        self.goal_position.xy()
    }
}

/// What an expert recorded along one episode: the dense ground truth of `{split}_gt.json.gz`.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    /// Positions at every control step, the start first [m].
    pub locations: Vec<Point3<f64>>,
    /// The expert's actions, one per step.
    pub actions: GroundTruthActions,
    /// Steps that moved forward.
    pub forward_steps: u64,
}

/// Expert actions: continuous `[v, ω]` here and in Robo-VLN; the discrete action ids of a
/// VLN-CE file are kept as they are.
#[derive(Debug, Clone, PartialEq)]
pub enum GroundTruthActions {
    /// `[v, ω]` per step [m/s, rad/s].
    Velocity(Vec<[f64; 2]>),
    /// VLN-CE action ids (0 stop, 1 forward, 2 left, 3 right).
    Discrete(Vec<i64>),
}

impl GroundTruthActions {
    /// Steps recorded.
    pub fn len(&self) -> usize {
        match self {
            Self::Velocity(a) => a.len(),
            Self::Discrete(a) => a.len(),
        }
    }

    /// Whether no step is recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
