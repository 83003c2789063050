//! The pure physics of the virtual plant: the trunk-bending machine with a subject in it,
//! reduced to the table plane (the sagittal plane; gravity is normal to it).
//!
//! Words: a *body* is one planar rigid body (pelvis/S1, L5..L1, HAUT); a *level* is one disc with
//! everything that crosses it (L5/S1 .. T12/L1); a *thread* is one straight force line (a ligament
//! sub-structure, a facet spring or a lumped MTU); a *sub-step* is one integrator step inside
//! [`Plant::step`]. The model follows the paper's sect. 2.5 (tables 2, 4, 5, appendix); every
//! choice where the paper is silent is argued in `sim-plant/MODEL.md`.
//!
//! No I/O, no clocks, no threads, no allocation per step; the same inputs give the same bits.

mod model;
mod muscle;
pub mod params;
pub mod validation;
mod vec2;

pub use model::{
    DriveCommand, DriveCommands, DriveMode, HAND_DAMPING_NMS_PER_DEG, HAND_GUIDE_VELOCITY_DEG_S,
    HAND_MAX_TORQUE_NM, HAND_STIFFNESS_NM_PER_DEG, Hand, LIGAMENT_GROUPS, LigamentOutput,
    MachineGeometry, Plant, PlantOutputs,
};
pub use params::{MuscleSet, ParamsError, PlantParams, SUBJECTS};
