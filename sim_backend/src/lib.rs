//! robovln-sim: the world the robot drives in.
//!
//! Scenes from three sources (procedural apartments, Sweet Home 3D homes, glTF meshes) become
//! one [`Scene`]; from it come the navigability grid and geodesic fields ([`nav`]), the robot's
//! kinematics and collisions ([`robot`]), the high-level oracle ([`oracle`]), episodes and their
//! files ([`episode`]) and the task metrics ([`metrics`]), as `DESIGN.md` §3 describes. It
//! knows nothing of the policy or of IPC: the runtime drives it.

pub mod episode;
mod error;
mod geom;
pub mod map;
pub mod metrics;
pub mod nav;
pub mod oracle;
pub mod robot;
pub mod scene;
pub mod sensor;

pub use error::SimError;
pub use scene::Scene;
