//! The pinhole camera both renderers share.

use nalgebra::{Point3, Vector3};
use robovln_config::Config;

/// A pinhole camera on the robot: square pixels, the principal point at the image centre,
/// mounted level, facing along the robot's heading.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Image width [px].
    pub width: u32,
    /// Image height [px].
    pub height: u32,
    /// Horizontal field of view [rad].
    pub hfov_rad: f64,
    /// Optical centre above the floor [m].
    pub mount_height_m: f64,
    /// Optical centre ahead of the robot's centre [m].
    pub mount_forward_m: f64,
    /// Nearer depth reads as this [m].
    pub depth_min_m: f64,
    /// Farther depth, and nothing hit, reads as this [m].
    pub depth_max_m: f64,
}

impl Camera {
    /// The camera of `[sensor]` on the robot of `[robot]`.
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            width: cfg.sensor.width,
            height: cfg.sensor.height,
            hfov_rad: cfg.sensor.hfov_deg.to_radians(),
            mount_height_m: cfg.robot.camera_height_m,
            mount_forward_m: 0.0,
            depth_min_m: cfg.sensor.depth_min_m,
            depth_max_m: cfg.sensor.depth_max_m,
        }
    }

    /// The same camera at another image size.
    pub fn with_size(&self, width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            ..self.clone()
        }
    }

    /// Focal length [px].
    pub fn focal_px(&self) -> f64 {
        f64::from(self.width) / 2.0 / (self.hfov_rad / 2.0).tan()
    }

    /// Pixels in a frame.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Where the camera is and looks with the robot at `(x, y, yaw)` on a floor at `floor_z`.
    pub fn view(&self, floor_z: f64, x: f64, y: f64, yaw: f64) -> View {
        let forward = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        View {
            eye: Point3::new(x, y, floor_z + self.mount_height_m) + forward * self.mount_forward_m,
            forward,
            left: Vector3::new(-yaw.sin(), yaw.cos(), 0.0),
            up: Vector3::z(),
        }
    }

    /// The rays of a view, with what every pixel shares worked out once.
    pub fn rays(&self, view: &View) -> Rays {
        let f = self.focal_px();
        Rays {
            forward: view.forward,
            right_per_px: -view.left / f,
            down_per_px: -view.up / f,
            u0: 0.5 - f64::from(self.width) / 2.0,
            v0: 0.5 - f64::from(self.height) / 2.0,
        }
    }

    /// The ray through the centre of pixel `(u, v)` (from the top left), scaled so its
    /// component along the optical axis is 1: the distance along it is the depth.
    pub fn ray(&self, view: &View, u: u32, v: u32) -> Vector3<f64> {
        self.rays(view).through(u, v)
    }
}

/// The pixel rays of one view: see [`Camera::ray`].
#[derive(Debug, Clone, Copy)]
pub struct Rays {
    forward: Vector3<f64>,
    right_per_px: Vector3<f64>,
    down_per_px: Vector3<f64>,
    u0: f64,
    v0: f64,
}

impl Rays {
    /// The ray through the centre of pixel `(u, v)`.
    pub fn through(&self, u: u32, v: u32) -> Vector3<f64> {
        self.forward
            + self.right_per_px * (f64::from(u) + self.u0)
            + self.down_per_px * (f64::from(v) + self.v0)
    }
}

/// A camera pose in the world: the optical centre and its axes (z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Optical centre [m].
    pub eye: Point3<f64>,
    /// Optical axis (unit).
    pub forward: Vector3<f64>,
    /// Image left (unit).
    pub left: Vector3<f64>,
    /// Image up (unit).
    pub up: Vector3<f64>,
}
