//! robovln-sim: the world the robot drives in.
//!
//! Scenes (procedural apartments, Sweet Home 3D homes, glTF meshes), navigability, the robot's
//! kinematics and collisions, the RGB-D sensor, the oracle, episodes and metrics, as
//! `DESIGN.md` §3 describes. It knows nothing of the policy or of IPC: the runtime drives it.
//! The world arrives with the issues that build it; this crate holds its place in the layering.
