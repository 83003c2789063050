//! The plant: bodies, force elements, contacts, machine, drives and the integrator.
//!
//! Frames: global x cranial along the tables, y ventral, angles counter-clockwise (flexion
//! positive). A body's local frame has x along its long axis (cranial) and y ventral; the paper's
//! table-4 coordinates (x ventral, z cranial) are swapped into it on construction.

// Parallel fixed-size arrays (bodies, levels, machine joints) are indexed together on purpose.
#![allow(clippy::needless_range_loop)]

use super::muscle::{Mtu, powr};
use super::params::{DriveParams, LigamentThread, MtuPath, MuscleSet, ParamsError, PlantParams};
use super::vec2::V2;

/// Number of bodies: pelvis/S1, L5, L4, L3, L2, L1, HAUT.
pub(crate) const NB: usize = 7;
/// Number of IVD levels: L5/S1, L4/5, L3/4, L2/3, L1/2, T12/L1.
pub(crate) const NJ: usize = 6;
const HAUT: usize = 6;
/// Index of the L4/5 level (lower body L5 = 1, upper L4 = 2).
pub(crate) const L45: usize = 1;
/// Gravity, normal to the table plane, m/s^2 (only loads the out-of-plane supports).
const G: f64 = 9.81;
/// Height of the S1 cranial endplate centre above the S1 body centre, m. CHOICE.
const S1_ENDPLATE_M: f64 = 0.015;
/// Height of the T12 vertebral body, m. CHOICE (as L1).
const T12_HEIGHT_M: f64 = 0.025;

/// Safety factor on the disc stability bound of [`Plant::stable_substep_s`] (calibrated: at
/// 0.25 ms the default plant went unstable at about 0.95 of the bound).
const SUBSTEP_SAFETY: f64 = 0.7;
/// Smallest sub-step the plant takes, s.
const MIN_SUBSTEP_S: f64 = 1e-6;

/// Ligament groups in output order.
pub const LIGAMENT_GROUPS: [&str; 5] = ["ALL", "PLL", "LF", "ISL", "SSL"];

/// What a drive's inner loop does this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriveMode {
    /// No torque at all (power stage off): the axis turns freely.
    Free,
    /// Torque mode: the motor produces this torque (within the limit), N m.
    Torque {
        /// Target torque at the axis, N m.
        torque_nm: f64,
    },
    /// Velocity mode: PI velocity loop, deg/s.
    Velocity {
        /// Target axis velocity, deg/s.
        velocity_deg_s: f64,
    },
    /// Position mode: P position loop over the PI velocity loop, deg.
    Position {
        /// Target axis angle, deg.
        angle_deg: f64,
    },
}

/// A command to one drive: its mode and the torque limit to apply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveCommand {
    /// Mode and target.
    pub mode: DriveMode,
    /// Torque limit (0x6072), N m; the drive also never exceeds its hardware peak.
    pub max_torque_nm: f64,
}

impl DriveCommand {
    /// A free (unpowered) drive.
    pub const FREE: DriveCommand = DriveCommand {
        mode: DriveMode::Free,
        max_torque_nm: 0.0,
    };
}

/// Commands to both drives for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveCommands {
    /// Drive A (flexion/extension, axis A).
    pub a: DriveCommand,
    /// Drive B (length adjustment, joint B).
    pub b: DriveCommand,
}

impl DriveCommands {
    /// Both drives free (no torque).
    pub const FREE: DriveCommands = DriveCommands {
        a: DriveCommand::FREE,
        b: DriveCommand::FREE,
    };
}

/// The investigator's hands on the mobile table (sect. 2.2: neutral and ROM are found by moving
/// the table by hand in idle mode). The push acts at hinge S, at right angles to A-S, so it is a
/// torque about axis A on the machine (flexion positive) that the strain gauge, on the motor
/// shaft, does not see.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Hand {
    /// Hands off the table.
    #[default]
    Off,
    /// A steady push, N m about axis A.
    Torque {
        /// Torque about axis A, N m (flexion positive).
        torque_nm: f64,
    },
    /// The hands guide the table towards an angle of A, as a compliant arm does: a spring and
    /// damper about axis A ([`HAND_STIFFNESS_NM_PER_DEG`], [`HAND_DAMPING_NMS_PER_DEG`]), the push
    /// never beyond [`HAND_MAX_TORQUE_NM`].
    Guide {
        /// The angle of A the hands move the table to, deg.
        angle_a_deg: f64,
    },
}

/// The largest torque about axis A the investigator's hands exert, N m (CHOICE: a two-handed
/// push of about 150 N at the 0.42 m of |AS|).
pub const HAND_MAX_TORQUE_NM: f64 = 60.0;
/// Stiffness of the guiding hands about axis A, N m/deg (CHOICE: 115 N m/rad is 650 N/m at S,
/// within the hundreds of N/m of a human arm's end-point stiffness, Mussa-Ivaldi et al. 1985;
/// against the subject's ~1 N m/deg the table stops a third of the way short of the aim, as a
/// hand does that meets resistance).
pub const HAND_STIFFNESS_NM_PER_DEG: f64 = 2.0;
/// How fast the guiding hands move their aim, deg/s (CHOICE: the investigator moves the table
/// slowly to the extremes, at the paper's 10 deg/s of the protocols, sect. 2.2, well inside the
/// supervisor's velocity bound).
pub const HAND_GUIDE_VELOCITY_DEG_S: f64 = 10.0;
/// Damping of the guiding hands about axis A, N m s/deg (CHOICE: about critical for the table,
/// lever and coupled subject, ~4.5 kg m^2, with the stiffness above: the investigator moves
/// the table to the aim without overshoot).
pub const HAND_DAMPING_NMS_PER_DEG: f64 = 0.8;

impl Hand {
    /// The torque about axis A at angle `angle_deg` and velocity `velocity_deg_s` of A, N m, the
    /// guiding hands aiming at `aim_deg` moving at `aim_velocity_deg_s`.
    pub fn torque_nm(
        &self,
        angle_deg: f64,
        velocity_deg_s: f64,
        aim_deg: f64,
        aim_velocity_deg_s: f64,
    ) -> f64 {
        let t = match *self {
            Hand::Off => 0.0,
            Hand::Torque { torque_nm } => torque_nm,
            Hand::Guide { .. } => {
                HAND_STIFFNESS_NM_PER_DEG * (aim_deg - angle_deg)
                    + HAND_DAMPING_NMS_PER_DEG * (aim_velocity_deg_s - velocity_deg_s)
            }
        };
        if t.is_finite() {
            t.clamp(-HAND_MAX_TORQUE_NM, HAND_MAX_TORQUE_NM)
        } else {
            0.0
        }
    }
}

/// Force and strain of one ligament group at L4/5.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LigamentOutput {
    /// Sum of the group's thread forces, N.
    pub force_n: f64,
    /// Strain of the middle (or only) thread, (l - L0) / L0.
    pub strain: f64,
    /// Largest thread force relative to that thread's F_B (>= 1: past point B).
    pub max_force_over_fb: f64,
}

/// Everything the plant reports after a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantOutputs {
    /// Simulated time, s.
    pub time_s: f64,
    /// Strain-gauge torque on axis A (shaft torque), N m.
    pub torque_a_nm: f64,
    /// Strain-gauge torque on axis B, N m.
    pub torque_b_nm: f64,
    /// Motor torque of drive A (after saturation), N m.
    pub motor_torque_a_nm: f64,
    /// Motor torque of drive B, N m.
    pub motor_torque_b_nm: f64,
    /// phi_A, deg.
    pub angle_a_deg: f64,
    /// phi_B (B-S relative to A-B), deg.
    pub angle_b_deg: f64,
    /// phi_S (mobile table relative to B-S), deg.
    pub angle_s_deg: f64,
    /// phi_AS: direction of line A-S from the global x axis, deg.
    pub angle_as_deg: f64,
    /// d phi_A / dt, deg/s.
    pub velocity_a_deg_s: f64,
    /// d phi_B / dt, deg/s.
    pub velocity_b_deg_s: f64,
    /// d phi_S / dt, deg/s.
    pub velocity_s_deg_s: f64,
    /// Lumbar angle phi (L1 against L5 midlines, sect. 2.3.2), deg.
    pub lumbar_angle_deg: f64,
    /// Joint angle phi_L4/5 (L4 against L5 midlines), deg.
    pub l45_angle_deg: f64,
    /// Net L4/5 joint torque on L5 from all structures crossing the joint, N m (flexion-resisting > 0).
    pub l45_torque_nm: f64,
    /// MTU share of the L4/5 torque, N m.
    pub l45_torque_mtu_nm: f64,
    /// Ligament share, N m.
    pub l45_torque_ligament_nm: f64,
    /// IVD share, N m.
    pub l45_torque_ivd_nm: f64,
    /// Facet share, N m.
    pub l45_torque_facet_nm: f64,
    /// Compressive force of the L4/5 IVD (local z), N (compression > 0).
    pub l45_ivd_compression_n: f64,
    /// Shear force of the L4/5 IVD in its mid-plane (local x, incl. eq. 3 damping), N: positive
    /// when the disc resists a ventral (anterior) displacement of L4 on L5 (anterior shear).
    pub l45_ivd_shear_n: f64,
    /// L4/5 ligaments in the order ALL, PLL, LF, ISL, SSL.
    pub l45_ligaments: [LigamentOutput; 5],
}

/// Derived machine geometry in the global frame (x cranial, y ventral; origin at the initial pelvis COM), m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MachineGeometry {
    /// Position of axis A.
    pub axis_a_m: [f64; 2],
    /// Length A-B.
    pub ab_m: f64,
    /// Length B-S.
    pub bs_m: f64,
    /// Current distance A-S.
    pub as_m: f64,
    /// Current position of axis S.
    pub s_m: [f64; 2],
    /// Current centre of the L4/5 joint.
    pub l45_centre_m: [f64; 2],
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Frame {
    World,
    Table,
    Body(usize),
}

#[derive(Debug, Clone, Copy)]
struct Stick {
    sticking: bool,
    anchor: V2,
}

#[derive(Debug, Clone)]
struct Ivd {
    lo_p: V2,
    lo_a: f64,
    up_p: V2,
    up_a: f64,
}

#[derive(Debug, Clone)]
struct Thread {
    lo_b: usize,
    lo_p: V2,
    up_b: usize,
    up_p: V2,
    rest: f64,
    fa: f64,
    dla: f64,
    kl: f64,
    nu: f64,
    fb: f64,
    scale: f64,
    group: usize,
    middle: bool,
}

#[derive(Debug, Clone)]
struct Facet {
    level: usize,
    lo_p: V2,
    up_p: V2,
}

#[derive(Debug, Clone)]
struct MtuEl {
    o_b: usize,
    o_p: V2,
    i_b: usize,
    i_p: V2,
    /// The MTU's path as configured (for [`MuscleSet::contains`]).
    path: MtuPath,
    mtu: Mtu,
}

#[derive(Debug, Clone)]
struct Normal {
    pt_frame: Frame,
    pt_local: V2,
    pl_frame: Frame,
    pl_point: V2,
    pl_normal: V2,
    stick: Stick,
}

#[derive(Debug, Clone)]
struct Support {
    body: usize,
    local: V2,
    surface: Frame,
    normal_n: f64,
    stick: Stick,
}

#[derive(Debug, Clone, Copy, Default)]
struct DriveState {
    integral: f64,
    torque: f64,
}

/// Cached world kinematics of one evaluation.
#[derive(Debug, Clone, Copy, Default)]
struct Kin {
    sc: [(f64, f64); NB],
    a: V2,
    b: V2,
    s: V2,
    sc_t: (f64, f64),
    om: [f64; 3],
    v_b: V2,
    v_s: V2,
}

/// The virtual plant: a subject in the trunk-bending machine.
#[derive(Debug, Clone)]
pub struct Plant {
    p: PlantParams,
    mass: [f64; NB],
    inertia: [f64; NB],
    pos: [V2; NB],
    th: [f64; NB],
    vel: [V2; NB],
    om: [f64; NB],
    acc: [V2; NB],
    alpha: [f64; NB],
    force: [V2; NB],
    torque: [f64; NB],
    q: [f64; 3],
    qd: [f64; 3],
    qdd: [f64; 3],
    qgen: [f64; 3],
    ab: f64,
    bs: f64,
    a_pos: V2,
    ivds: [Ivd; NJ],
    threads: Vec<Thread>,
    facets: Vec<Facet>,
    mtus: Vec<MtuEl>,
    facet_shift_m: [f64; NJ],
    normals: Vec<Normal>,
    supports: Vec<Support>,
    drives: [DriveState; 2],
    kin: Kin,
    time_s: f64,
    out: PlantOutputs,
    damping: bool,
    friction: bool,
    hand: Hand,
    /// Where the guiding hands aim now, deg of A (moves to the guide's angle at
    /// [`HAND_GUIDE_VELOCITY_DEG_S`]), and its velocity, deg/s.
    hand_aim: (f64, f64),
}

#[inline]
fn xz(p: [f64; 2]) -> V2 {
    // table-4 style [x ventral, z cranial] -> local (cranial, ventral)
    V2::new(p[1], p[0])
}

fn finite_or(name: &'static str, v: f64) -> Result<f64, ParamsError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ParamsError::OutOfRange {
            name,
            value: v,
            why: "geometry is not finite",
        })
    }
}

impl Plant {
    /// Build the plant in the paper's initial condition (sect. 2.5.11): neutral lumbar posture,
    /// IVD torques zero, ligaments and PEEs just slack, phi_A = -50 deg, the shoulder in the rail gap.
    pub fn new(params: PlantParams) -> Result<Plant, ParamsError> {
        params.validate()?;
        let p = params;
        let ls = p.scale.length;
        let ms = p.scale.mass;
        let b = &p.body;
        let deg = core::f64::consts::PI / 180.0;

        // Masses and inertias.
        let mut mass = [0.0; NB];
        let mut inertia = [0.0; NB];
        mass[0] = b.pelvis_mass_kg * ms;
        inertia[0] = b.pelvis_inertia_kgm2 * ms * ls * ls;
        for k in 0..5 {
            mass[k + 1] = b.vertebra_mass_kg[k] * ms;
            let rg = b.vertebra_gyration_m * ls;
            inertia[k + 1] = mass[k + 1] * rg * rg;
        }
        mass[HAUT] = b.haut_mass_kg * ms;
        inertia[HAUT] = b.haut_inertia_kgm2 * ms * ls * ls;

        // Vertebra-frame origin in each body frame (only the pelvis is offset), and endplates.
        let s1_origin = xz(b.s1_in_pelvis_m) * ls;
        // T12 (the HAUT's caudal vertebra) centre: half a vertebral height above its endplate.
        let t12_origin = V2::new((-b.haut_com_above_t12_m + 0.5 * T12_HEIGHT_M) * ls, 0.0);
        let origin = |i: usize| match i {
            0 => s1_origin,
            HAUT => t12_origin,
            _ => V2::ZERO,
        };
        let cranial_center = |i: usize| -> V2 {
            match i {
                0 => s1_origin + V2::new(S1_ENDPLATE_M * ls, 0.0),
                6 => V2::ZERO,
                k => V2::new(0.5 * b.vertebra_height_m[k - 1] * ls, 0.0),
            }
        };
        let caudal_center = |i: usize| -> V2 {
            match i {
                6 => V2::new(-b.haut_com_above_t12_m * ls, 0.0),
                k => V2::new(-0.5 * b.vertebra_height_m[k - 1] * ls, 0.0),
            }
        };

        // IVD triads at the disc mid-plane, aligned in the neutral posture (table 4).
        let mut ivds: Vec<Ivd> = Vec::with_capacity(NJ);
        for j in 0..NJ {
            let hd = b.disc_height_m[j] * ls;
            let e_c = b.endplate_deg[j][0] * deg;
            let e_k = b.endplate_deg[j + 1][1] * deg;
            ivds.push(Ivd {
                lo_p: cranial_center(j) + V2::unit(e_c) * (0.5 * hd),
                lo_a: e_c,
                up_p: caudal_center(j + 1) - V2::unit(e_k) * (0.5 * hd),
                up_a: e_k,
            });
        }

        // Neutral posture: HAUT along global x; chain up from the pelvis.
        let mut joint_sum = 0.0;
        for iv in &ivds {
            joint_sum += iv.lo_a - iv.up_a;
        }
        let mut th = [0.0; NB];
        let mut pos = [V2::ZERO; NB];
        th[0] = -joint_sum;
        pos[0] = V2::ZERO;
        for j in 0..NJ {
            let (s, c) = th[j].sin_cos();
            let t = pos[j] + ivds[j].lo_p.rot(s, c);
            th[j + 1] = th[j] + ivds[j].lo_a - ivds[j].up_a;
            let (s1, c1) = th[j + 1].sin_cos();
            pos[j + 1] = t - ivds[j].up_p.rot(s1, c1);
        }
        let world = |i: usize, l: V2, pos: &[V2; NB], th: &[f64; NB]| {
            let (s, c) = th[i].sin_cos();
            pos[i] + l.rot(s, c)
        };
        let to_local = |i: usize, w: V2, pos: &[V2; NB], th: &[f64; NB]| {
            let (s, c) = th[i].sin_cos();
            (w - pos[i]).rot_inv(s, c)
        };
        // Joint centre and angle in the neutral posture.
        let joint_frame = |j: usize| {
            let (s, c) = th[j].sin_cos();
            (pos[j] + ivds[j].lo_p.rot(s, c), th[j] + ivds[j].lo_a)
        };

        // Ligaments: threads at (lever, +-L0/2) in the neutral joint frame (table 2).
        let lig = &p.ligaments;
        let groups: [&Vec<LigamentThread>; 5] = [&lig.all, &lig.pll, &lig.lf, &lig.isl, &lig.ssl];
        let mut threads = Vec::new();
        for j in 0..NJ {
            let (c, beta) = joint_frame(j);
            let (s, co) = beta.sin_cos();
            for (g, group) in groups.iter().enumerate() {
                let n = group.len();
                for (k, t) in group.iter().enumerate() {
                    let l0 = t.rest_length_m * ls;
                    // Table 2's r is dorsal-positive; local y is ventral.
                    let lo_w = c + V2::new(-0.5 * l0, -t.lever_m * ls).rot(s, co);
                    let up_w = c + V2::new(0.5 * l0, -t.lever_m * ls).rot(s, co);
                    let kl = (t.force_b_n - t.force_a_n) / (t.elong_b_m - t.elong_a_m);
                    let nu = kl * t.elong_a_m / t.force_a_n;
                    threads.push(Thread {
                        lo_b: j,
                        lo_p: to_local(j, lo_w, &pos, &th),
                        up_b: j + 1,
                        up_p: to_local(j + 1, up_w, &pos, &th),
                        rest: l0 * lig.rest_length_factor,
                        fa: t.force_a_n,
                        dla: t.elong_a_m,
                        kl,
                        nu: finite_or("ligaments.nu", nu)?,
                        fb: t.force_b_n,
                        scale: p.scale.ligament_stiffness,
                        group: g,
                        middle: k == n / 2,
                    });
                }
            }
        }

        // Facets: table-4 points (cranial of the lower body, caudal of the upper body).
        // The lower point is moved along the facet line so that the neutral distance is exactly
        // l_FAC,0: vanishing facet forces in the neutral posture (sect. 2.5.11).
        let mut facets = Vec::new();
        let mut facet_shift_m = [0.0; NJ];
        for j in 0..NJ {
            let mut lo = origin(j) + xz(b.facet_points_m[j][0]) * ls;
            let up = origin(j + 1) + xz(b.facet_points_m[j + 1][1]) * ls;
            let lo_w = world(j, lo, &pos, &th);
            let up_w = world(j + 1, up, &pos, &th);
            let d = up_w - lo_w;
            let dist = d.norm();
            let shift = dist - p.facets.rest_length_m;
            facet_shift_m[j] = shift;
            if dist > 0.0 {
                lo = to_local(j, lo_w + d * (shift / dist), &pos, &th);
            }
            // The two facets of a level coincide in the plane: one element counted per_level times.
            facets.push(Facet {
                level: j,
                lo_p: lo,
                up_p: up,
            });
        }

        // MTUs: straight threads; l_CE,opt from the neutral length (sect. 2.5.6).
        let mut mtus = Vec::new();
        for m in &p.muscles.mtus {
            if m.origin_body >= NB || m.insertion_body >= NB || m.origin_body == m.insertion_body {
                return Err(ParamsError::OutOfRange {
                    name: "muscles.mtus.body",
                    value: m.insertion_body as f64,
                    why: "bodies are 0..=6 and differ",
                });
            }
            let o_p = origin(m.origin_body) + xz(m.origin_m) * ls;
            let i_p = origin(m.insertion_body) + xz(m.insertion_m) * ls;
            let l = (world(m.insertion_body, i_p, &pos, &th)
                - world(m.origin_body, o_p, &pos, &th))
            .norm();
            let fmax = m.fmax_n * p.scale.muscle_fmax;
            mtus.push(MtuEl {
                o_b: m.origin_body,
                o_p,
                i_b: m.insertion_body,
                i_p,
                path: *m,
                mtu: Mtu::new(&p.muscles, fmax, l, m.see_fraction),
            });
        }

        // Machine: S under the shoulder, K 18 cm from S in the rail gap, A at the base table edge.
        let mc = p.machine;
        let ct = p.contacts;
        let shoulder_local = V2::new(b.shoulder_above_com_m * ls, 0.0);
        let s_w = world(HAUT, shoulder_local, &pos, &th);
        let k_y = -(ct.roll_plane_dorsal_m + 0.5 * ct.rail_gap_m);
        let k_x = b.shoulder_above_com_m * ls - (mc.k_from_s_m.powi(2) - k_y * k_y).max(0.0).sqrt();
        let k_w = world(HAUT, V2::new(k_x, k_y), &pos, &th);
        let th_t = th[HAUT];
        let (st, ct_) = th_t.sin_cos();
        let k_table = (k_w - s_w).rot_inv(st, ct_);
        let (l45_c, _) = joint_frame(L45);
        let phi_as0 = (mc.initial_phi_a_deg - mc.phi_a_at_as_zero_deg) * deg;
        let a_x = l45_c.x + mc.a_cranial_of_l45_m * ls;
        let as_len = (s_w.x - a_x) / phi_as0.cos();
        let a_pos = V2::new(a_x, s_w.y - as_len * phi_as0.sin());
        let q0 = mc.initial_phi_a_deg * deg;
        let b_w = a_pos + V2::unit(q0) * mc.ab_m;
        let bs_vec = s_w - b_w;
        let bs = bs_vec.norm();
        let q1 = bs_vec.y.atan2(bs_vec.x) - q0;
        let q2 = th_t - q0 - q1;
        finite_or("machine.geometry", as_len + bs + q1 + q2)?;

        // Contacts (appendix).
        let mut normals = Vec::new();
        let stick0 = Stick {
            sticking: true,
            anchor: V2::ZERO,
        };
        // Shoulder rail: roll plane 5 cm dorsal of the HAUT COM (normal dorsal) and belt plane 1 cm
        // further (normal ventral); two roll points at K (lower/upper) each.
        for _ in 0..2 {
            normals.push(Normal {
                pt_frame: Frame::Table,
                pt_local: k_table,
                pl_frame: Frame::Body(HAUT),
                pl_point: V2::new(0.0, -ct.roll_plane_dorsal_m),
                pl_normal: V2::new(0.0, -1.0),
                stick: stick0,
            });
            normals.push(Normal {
                pt_frame: Frame::Table,
                pt_local: k_table,
                pl_frame: Frame::Body(HAUT),
                pl_point: V2::new(0.0, -ct.roll_plane_dorsal_m - ct.rail_gap_m),
                pl_normal: V2::new(0.0, 1.0),
                stick: stick0,
            });
        }
        // Pelvis clamp: pads fixed to the base table 5 cm footward of A, planes on the pelvis,
        // pre-compressed; two pads (6 cm and 30 cm above the table) on each side.
        let clamp_x = a_pos.x - ct.clamp_footward_of_a_m * ls;
        for side in [-1.0, 1.0] {
            let n_w = V2::new(0.0, side); // outward normal of the pelvis surface (dorsal -y, ventral +y)
            let pad = V2::new(clamp_x, pos[0].y + side * ct.pelvis_half_depth_m * ls);
            let plane_w = pad + n_w * ct.clamp_precompression_m;
            let (s0, c0) = th[0].sin_cos();
            for _ in 0..2 {
                normals.push(Normal {
                    pt_frame: Frame::World,
                    pt_local: pad,
                    pl_frame: Frame::Body(0),
                    pl_point: (plane_w - pos[0]).rot_inv(s0, c0),
                    pl_normal: n_w.rot_inv(s0, c0),
                    stick: stick0,
                });
            }
        }
        // Out-of-plane supports: friction only in the plane.
        let haut_w = mass[HAUT] * G;
        let supports = vec![
            Support {
                body: HAUT,
                local: V2::new(b.shoulder_above_com_m * ls, 0.04),
                surface: Frame::Table,
                normal_n: 0.5 * haut_w,
                stick: stick0,
            },
            Support {
                body: HAUT,
                local: V2::new(b.shoulder_above_com_m * ls, -0.04),
                surface: Frame::Table,
                normal_n: 0.5 * haut_w,
                stick: stick0,
            },
            Support {
                body: 0,
                local: V2::new(0.058 * ls, 0.0),
                surface: Frame::World,
                normal_n: mass[0] * G,
                stick: stick0,
            },
            Support {
                body: 0,
                local: V2::new(-0.08 * ls, 0.05 * ls),
                surface: Frame::World,
                normal_n: ct.legs_weight_n * ms,
                stick: stick0,
            },
        ];

        let damping = p.switches.damping;
        let friction = p.switches.friction;
        let ab = mc.ab_m;
        let ivds: [Ivd; NJ] = match ivds.try_into() {
            Ok(a) => a,
            Err(_) => {
                return Err(ParamsError::OutOfRange {
                    name: "ivd",
                    value: 0.0,
                    why: "six levels",
                });
            }
        };
        let mut plant = Plant {
            p,
            mass,
            inertia,
            pos,
            th,
            vel: [V2::ZERO; NB],
            om: [0.0; NB],
            acc: [V2::ZERO; NB],
            alpha: [0.0; NB],
            force: [V2::ZERO; NB],
            torque: [0.0; NB],
            q: [q0, q1, q2],
            qd: [0.0; 3],
            qdd: [0.0; 3],
            qgen: [0.0; 3],
            ab,
            bs,
            a_pos,
            ivds,
            threads,
            facets,
            mtus,
            facet_shift_m,
            normals,
            supports,
            drives: [DriveState::default(); 2],
            kin: Kin::default(),
            time_s: 0.0,
            out: PlantOutputs::default(),
            damping,
            friction,
            hand: Hand::Off,
            hand_aim: (0.0, 0.0),
        };
        plant.kinematics();
        plant.reset_anchors();
        plant.evaluate(None);
        plant.update_outputs();
        Ok(plant)
    }

    /// The parameters this plant was built from.
    pub fn params(&self) -> &PlantParams {
        &self.p
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The outputs of the last step.
    pub fn outputs(&self) -> &PlantOutputs {
        &self.out
    }

    /// Turn eq. (3) damping (and the MTUs' CE/SDE dissipation) and contact friction on or off.
    pub fn set_dissipation(&mut self, damping: bool, friction: bool) {
        self.damping = damping;
        self.friction = friction;
        self.reset_anchors();
    }

    /// Set the neural stimulation u (0..=1, clamped) of the MTUs in `muscles` from now on: the
    /// input of their Hatze activation dynamics (sect. 2.5.5; the paper holds u = 0.02). A
    /// spastic or contracting subject is a rising u; the active state follows with time
    /// constant 1/m (~90 ms) and the CE adds its active Hill force (force-length and
    /// force-velocity, `shared/reference/muscle-model.md`).
    pub fn set_stimulation(&mut self, muscles: MuscleSet, u: f64) {
        for m in self.mtus.iter_mut().filter(|m| muscles.contains(&m.path)) {
            m.mtu.set_stimulation(u);
        }
    }

    /// Put the investigator's hands on the mobile table (or take them off: [`Hand::Off`]).
    pub fn set_hand(&mut self, hand: Hand) {
        if !matches!(self.hand, Hand::Guide { .. }) {
            self.hand_aim = (self.out.angle_a_deg, 0.0);
        }
        self.hand = hand;
    }

    /// The investigator's hands as set.
    pub fn hand(&self) -> Hand {
        self.hand
    }

    /// The largest stimulation u of the MTUs in `muscles` (0 when the set is empty).
    pub fn stimulation(&self, muscles: MuscleSet) -> f64 {
        self.mtus
            .iter()
            .filter(|m| muscles.contains(&m.path))
            .map(|m| m.mtu.stimulation())
            .fold(0.0, f64::max)
    }

    /// The largest active state q of the MTUs in `muscles` (0..1).
    pub fn active_state(&self, muscles: MuscleSet) -> f64 {
        self.mtus
            .iter()
            .filter(|m| muscles.contains(&m.path))
            .map(|m| m.mtu.active_state())
            .fold(0.0, f64::max)
    }

    /// Set the machine's joint velocities (phi_A, phi_B, phi_S), deg/s: for tests that start moving.
    pub fn set_machine_velocity_deg_s(&mut self, velocity_deg_s: [f64; 3]) {
        let deg = core::f64::consts::PI / 180.0;
        for (qd, v) in self.qd.iter_mut().zip(velocity_deg_s) {
            *qd = v * deg;
        }
        self.kinematics();
        self.evaluate(None);
    }

    /// Let the subject lie still for `seconds` as before the paper's ramp (sect. 2.5.11,
    /// 2.5.12): table A free (M_A = 0), joint B held where it is, so that the energy left in the
    /// initial condition is dissipated and what follows starts near equilibrium.
    pub fn settle(&mut self, seconds: f64) -> &PlantOutputs {
        if !(seconds.is_finite() && seconds > 0.0) {
            return &self.out;
        }
        let commands = DriveCommands {
            a: DriveCommand {
                mode: DriveMode::Torque { torque_nm: 0.0 },
                max_torque_nm: self.p.drive_a.peak_torque_nm,
            },
            b: DriveCommand {
                mode: DriveMode::Position {
                    angle_deg: self.out.angle_b_deg,
                },
                max_torque_nm: self.p.drive_b.peak_torque_nm,
            },
        };
        let period_s = super::validation::SAMPLE_PERIOD_S;
        let steps = (seconds / period_s).round().max(0.0) as usize;
        for _ in 0..steps {
            self.step(&commands, period_s);
        }
        &self.out
    }

    /// Advance by `period_s` with equal inner sub-steps no longer than the configured maximum,
    /// holding `commands` over the period. Returns the outputs at the end.
    pub fn step(&mut self, commands: &DriveCommands, period_s: f64) -> &PlantOutputs {
        if !(period_s.is_finite() && period_s > 0.0) {
            return &self.out;
        }
        let h_max = self.stable_substep_s();
        let n = (period_s / h_max).ceil().max(1.0) as usize;
        let h = period_s / n as f64;
        for _ in 0..n {
            self.substep(commands, h);
        }
        self.update_outputs();
        &self.out
    }

    /// The sub-step for the coming period: the configured maximum, reduced when the discs are
    /// loaded so far that their stiffness and eq. (3) damping would make the explicit step unstable.
    /// Bound of a damped oscillator, h < (2/w)(sqrt(1 + z^2) - z), for the stiffest chain mode
    /// (a vertebra against both neighbours, four disc springs and dampers), with a safety factor.
    /// It depends on the state only, so the run stays deterministic.
    pub fn stable_substep_s(&self) -> f64 {
        let h_cfg = self.p.integrator.max_substep_s;
        let pr = &self.p.ivd;
        let ks = self.p.scale.ivd_stiffness;
        let m = self.mass[1..HAUT]
            .iter()
            .fold(f64::INFINITY, |a, &b| a.min(b));
        let mut h = h_cfg;
        for j in 0..NJ {
            let iv = &self.ivds[j];
            let (pl, _) = self.point(Frame::Body(j), iv.lo_p);
            let (pu, _) = self.point(Frame::Body(j + 1), iv.up_p);
            let u = V2::unit(0.5 * (self.th[j] + iv.lo_a + self.th[j + 1] + iv.up_a));
            let c_mm = (-(pu - pl).dot(u)).max(0.0);
            let force = ks * (pr.axial_k1_n_per_m * c_mm + pr.axial_k3_n_per_m3 * c_mm.powi(3));
            let k = 4.0 * ks * (pr.axial_k1_n_per_m + 3.0 * pr.axial_k3_n_per_m3 * c_mm * c_mm);
            let c = if self.damping {
                4.0 * pr.damping_s_per_m * force
            } else {
                0.0
            };
            let w = (k / m).sqrt();
            let z = c / (2.0 * (k * m).sqrt());
            let bound = SUBSTEP_SAFETY * (2.0 / w) * ((1.0 + z * z).sqrt() - z);
            if bound.is_finite() {
                h = h.min(bound);
            }
        }
        // Facets: quartic springs (stiffness per_level * v C d^(v-1)) with eq. (3) damping, acting
        // about 3.5 cm from the COM, so the light rotational inertia counts.
        let fp = &self.p.facets;
        for f in &self.facets {
            let j = f.level;
            let (_, _, _, l, _) = self.line(j, f.lo_p, j + 1, f.up_p);
            let d = l - fp.rest_length_m;
            if d <= 0.0 {
                continue;
            }
            let force = f64::from(fp.per_level) * fp.coefficient * powr(d, fp.exponent);
            let k = 2.0 * fp.exponent * force / d;
            let c = if self.damping {
                2.0 * fp.damping_s_per_m * force
            } else {
                0.0
            };
            let r2 = f.up_p.dot(f.up_p).max(f.lo_p.dot(f.lo_p)).max(1e-6);
            let m_eff = m.min(
                self.inertia[1..HAUT]
                    .iter()
                    .fold(f64::INFINITY, |a, &b| a.min(b))
                    / r2,
            );
            let w = (k / m_eff).sqrt();
            let z = c / (2.0 * (k * m_eff).sqrt());
            let bound = SUBSTEP_SAFETY * (2.0 / w) * ((1.0 + z * z).sqrt() - z);
            if bound.is_finite() {
                h = h.min(bound);
            }
        }
        h.max(MIN_SUBSTEP_S)
    }

    /// Velocity Verlet (kick-drift-kick); velocity-dependent forces see the half-step velocity.
    fn substep(&mut self, cmd: &DriveCommands, h: f64) {
        let hh = 0.5 * h;
        for i in 0..NB {
            self.vel[i] += self.acc[i] * hh;
            self.om[i] += self.alpha[i] * hh;
            self.pos[i] += self.vel[i] * h;
            self.th[i] += self.om[i] * h;
        }
        for k in 0..3 {
            self.qd[k] += self.qdd[k] * hh;
            self.q[k] += self.qd[k] * h;
        }
        self.time_s += h;
        self.kinematics();
        self.drive_loops(cmd, h);
        self.evaluate(Some(h));
        for i in 0..NB {
            self.vel[i] += self.acc[i] * hh;
            self.om[i] += self.alpha[i] * hh;
        }
        for k in 0..3 {
            self.qd[k] += self.qdd[k] * hh;
        }
    }

    fn drive_loops(&mut self, cmd: &DriveCommands, h: f64) {
        let deg = core::f64::consts::PI / 180.0;
        let axes = [
            (cmd.a, self.p.drive_a, 0usize),
            (cmd.b, self.p.drive_b, 1usize),
        ];
        for (c, dp, k) in axes {
            let st = &mut self.drives[k];
            // A non-finite limit means no torque (fail safe), never the hardware peak.
            let limit = if c.max_torque_nm.is_finite() {
                c.max_torque_nm.abs().min(dp.peak_torque_nm)
            } else {
                0.0
            };
            st.torque = match c.mode {
                DriveMode::Free => {
                    st.integral = 0.0;
                    0.0
                }
                DriveMode::Torque { torque_nm } => {
                    st.integral = 0.0;
                    if torque_nm.is_finite() {
                        torque_nm.clamp(-limit, limit)
                    } else {
                        0.0
                    }
                }
                DriveMode::Velocity { velocity_deg_s } => {
                    velocity_loop(st, &dp, velocity_deg_s * deg, self.qd[k], limit, h)
                }
                DriveMode::Position { angle_deg } => {
                    let vmax = dp.max_velocity_deg_s * deg;
                    let w =
                        (dp.kp_position_per_s * (angle_deg * deg - self.q[k])).clamp(-vmax, vmax);
                    velocity_loop(st, &dp, w, self.qd[k], limit, h)
                }
            };
        }
    }

    fn reset_anchors(&mut self) {
        self.kinematics();
        for i in 0..self.normals.len() {
            let c = &self.normals[i];
            let (pw, _) = self.point(c.pt_frame, c.pt_local);
            let a = self.to_frame(c.pl_frame, pw);
            self.normals[i].stick = Stick {
                sticking: true,
                anchor: a,
            };
        }
        for i in 0..self.supports.len() {
            let c = &self.supports[i];
            let (pw, _) = self.point(Frame::Body(c.body), c.local);
            let a = self.to_frame(c.surface, pw);
            self.supports[i].stick = Stick {
                sticking: true,
                anchor: a,
            };
        }
    }

    fn kinematics(&mut self) {
        let k = &mut self.kin;
        for i in 0..NB {
            k.sc[i] = self.th[i].sin_cos();
        }
        let t0 = self.q[0];
        let t1 = t0 + self.q[1];
        let t2 = t1 + self.q[2];
        k.om = [
            self.qd[0],
            self.qd[0] + self.qd[1],
            self.qd[0] + self.qd[1] + self.qd[2],
        ];
        k.a = self.a_pos;
        k.b = k.a + V2::unit(t0) * self.ab;
        k.s = k.b + V2::unit(t1) * self.bs;
        k.sc_t = t2.sin_cos();
        k.v_b = (k.b - k.a).perp_scaled(k.om[0]);
        k.v_s = k.v_b + (k.s - k.b).perp_scaled(k.om[1]);
    }

    #[inline]
    fn point(&self, f: Frame, l: V2) -> (V2, V2) {
        match f {
            Frame::World => (l, V2::ZERO),
            Frame::Table => {
                let (s, c) = self.kin.sc_t;
                let r = l.rot(s, c);
                (self.kin.s + r, self.kin.v_s + r.perp_scaled(self.kin.om[2]))
            }
            Frame::Body(i) => {
                let (s, c) = self.kin.sc[i];
                let r = l.rot(s, c);
                (self.pos[i] + r, self.vel[i] + r.perp_scaled(self.om[i]))
            }
        }
    }

    /// Velocity of frame `f` at world point `w`.
    #[inline]
    fn frame_velocity_at(&self, f: Frame, w: V2) -> V2 {
        match f {
            Frame::World => V2::ZERO,
            Frame::Table => self.kin.v_s + (w - self.kin.s).perp_scaled(self.kin.om[2]),
            Frame::Body(i) => self.vel[i] + (w - self.pos[i]).perp_scaled(self.om[i]),
        }
    }

    #[inline]
    fn to_frame(&self, f: Frame, w: V2) -> V2 {
        match f {
            Frame::World => w,
            Frame::Table => {
                let (s, c) = self.kin.sc_t;
                (w - self.kin.s).rot_inv(s, c)
            }
            Frame::Body(i) => {
                let (s, c) = self.kin.sc[i];
                (w - self.pos[i]).rot_inv(s, c)
            }
        }
    }

    #[inline]
    fn dir(&self, f: Frame, l: V2) -> V2 {
        match f {
            Frame::World => l,
            Frame::Table => {
                let (s, c) = self.kin.sc_t;
                l.rot(s, c)
            }
            Frame::Body(i) => {
                let (s, c) = self.kin.sc[i];
                l.rot(s, c)
            }
        }
    }

    #[inline]
    fn apply(&mut self, f: Frame, w: V2, force: V2) {
        match f {
            Frame::World => {}
            Frame::Table => {
                let k = &self.kin;
                self.qgen[0] += (w - k.a).cross(force);
                self.qgen[1] += (w - k.b).cross(force);
                self.qgen[2] += (w - k.s).cross(force);
            }
            Frame::Body(i) => {
                self.force[i] += force;
                self.torque[i] += (w - self.pos[i]).cross(force);
            }
        }
    }

    /// IVD j: (force on upper at its triad, pure torque on upper, pure torque on lower,
    /// upper triad point, lower triad point, compressive axial force incl. damping, shear force
    /// incl. damping along the mean triad's ventral axis, positive when it resists a ventral
    /// displacement of the upper body).
    #[allow(clippy::type_complexity)]
    fn ivd_force(&self, j: usize) -> (V2, f64, f64, V2, V2, f64, f64) {
        let iv = &self.ivds[j];
        let pr = &self.p.ivd;
        let ks = self.p.scale.ivd_stiffness;
        let (pl, vl) = self.point(Frame::Body(j), iv.lo_p);
        let (pu, vu) = self.point(Frame::Body(j + 1), iv.up_p);
        let bl = self.th[j] + iv.lo_a;
        let bu = self.th[j + 1] + iv.up_a;
        let bm = 0.5 * (bl + bu);
        let delta = bu - bl;
        let u = V2::unit(bm);
        let w = V2::new(-u.y, u.x);
        let d = pu - pl;
        let dz = d.dot(u);
        let dx = d.dot(w);
        // dV/d dz and dV/d dx
        let vz = if dz < 0.0 {
            let c = -dz;
            -(pr.axial_k1_n_per_m * c + pr.axial_k3_n_per_m3 * c * c * c) * ks
        } else {
            pr.tension_k_n_per_m * dz * ks
        };
        let vx = pr.shear_k_n_per_m * dx * ks;
        let vb =
            (pr.bend_k1_nm_per_rad * delta + pr.bend_k3_nm_per_rad3 * delta * delta * delta) * ks;
        let mut f_u = -(u * vz + w * vx);
        let mut axial = -vz;
        if self.damping {
            let dv = vu - vl;
            let c = pr.damping_s_per_m * vz.abs();
            let fd = -(u * dv.dot(u) + w * dv.dot(w)) * c;
            axial += fd.dot(u);
            f_u += fd;
        }
        let g = vz * dx - vx * dz;
        let shear = -f_u.dot(w);
        (f_u, -vb - 0.5 * g, vb - 0.5 * g, pu, pl, axial, shear)
    }

    fn ivd_energy(&self, j: usize) -> f64 {
        let iv = &self.ivds[j];
        let pr = &self.p.ivd;
        let ks = self.p.scale.ivd_stiffness;
        let (pl, _) = self.point(Frame::Body(j), iv.lo_p);
        let (pu, _) = self.point(Frame::Body(j + 1), iv.up_p);
        let bl = self.th[j] + iv.lo_a;
        let bu = self.th[j + 1] + iv.up_a;
        let u = V2::unit(0.5 * (bl + bu));
        let w = V2::new(-u.y, u.x);
        let d = pu - pl;
        let dz = d.dot(u);
        let dx = d.dot(w);
        let delta = bu - bl;
        let ez = if dz < 0.0 {
            let c = -dz;
            0.5 * pr.axial_k1_n_per_m * c * c + 0.25 * pr.axial_k3_n_per_m3 * c.powi(4)
        } else {
            0.5 * pr.tension_k_n_per_m * dz * dz
        };
        ks * (ez
            + 0.5 * pr.shear_k_n_per_m * dx * dx
            + 0.5 * pr.bend_k1_nm_per_rad * delta * delta
            + 0.25 * pr.bend_k3_nm_per_rad3 * delta.powi(4))
    }

    /// Thread geometry: lower point, upper point, unit vector lower->upper, length, rate.
    #[inline]
    fn line(&self, lo_b: usize, lo_p: V2, up_b: usize, up_p: V2) -> (V2, V2, V2, f64, f64) {
        let (pl, vl) = self.point(Frame::Body(lo_b), lo_p);
        let (pu, vu) = self.point(Frame::Body(up_b), up_p);
        let d = pu - pl;
        let l = d.norm().max(1e-12);
        let e = d * (1.0 / l);
        (pl, pu, e, l, (vu - vl).dot(e))
    }

    #[inline]
    fn ligament_elastic(t: &Thread, l: f64) -> f64 {
        let dl = l - t.rest;
        if dl <= 0.0 {
            0.0
        } else if dl < t.dla {
            // (dl/dla)^nu as exp(nu ln x): the toe exponents are not integers.
            t.scale * t.fa * (t.nu * (dl / t.dla).ln()).exp()
        } else {
            t.scale * (t.fa + t.kl * (dl - t.dla))
        }
    }

    fn ligament_energy(t: &Thread, l: f64) -> f64 {
        let dl = l - t.rest;
        if dl <= 0.0 {
            0.0
        } else if dl < t.dla {
            t.scale * t.fa * t.dla / (t.nu + 1.0) * (dl / t.dla).powf(t.nu + 1.0)
        } else {
            let x = dl - t.dla;
            t.scale * (t.fa * t.dla / (t.nu + 1.0) + t.fa * x + 0.5 * t.kl * x * x)
        }
    }

    #[inline]
    fn facet_elastic(&self, l: f64) -> f64 {
        let f = &self.p.facets;
        let d = l - f.rest_length_m;
        if d <= 0.0 {
            0.0
        } else {
            f64::from(f.per_level) * f.coefficient * powr(d, f.exponent)
        }
    }

    /// Eq. (3): elastic force times (1 + d * rate), never pushing for a pulling element.
    #[inline]
    fn damped(&self, f_el: f64, d: f64, rate: f64) -> f64 {
        if self.damping {
            (f_el * (1.0 + d * rate)).max(0.0)
        } else {
            f_el
        }
    }

    /// Evaluate all forces at the current state; with `Some(h)` advance the internal states
    /// (CE lengths, activation, stick anchors) over the step h.
    fn evaluate(&mut self, advance: Option<f64>) {
        self.force = [V2::ZERO; NB];
        self.torque = [0.0; NB];
        self.qgen = [0.0; 3];
        // IVDs
        for j in 0..NJ {
            let (f_u, m_u, m_l, pu, pl, _, _) = self.ivd_force(j);
            self.apply(Frame::Body(j + 1), pu, f_u);
            self.apply(Frame::Body(j), pl, -f_u);
            self.torque[j + 1] += m_u;
            self.torque[j] += m_l;
        }
        // Ligaments
        let d_lig = self.p.ligaments.damping_s_per_m;
        for i in 0..self.threads.len() {
            let t = &self.threads[i];
            let (pl, vl) = self.point(Frame::Body(t.lo_b), t.lo_p);
            let (pu, vu) = self.point(Frame::Body(t.up_b), t.up_p);
            let d = pu - pl;
            let l2 = d.dot(d);
            if l2 <= t.rest * t.rest {
                continue; // slack: no force
            }
            let l = l2.sqrt();
            let e = d * (1.0 / l);
            let rate = (vu - vl).dot(e);
            let f_el = Self::ligament_elastic(t, l);
            if f_el > 0.0 {
                let tension = self.damped(f_el, d_lig, rate);
                let (lb, ub) = (t.lo_b, t.up_b);
                self.apply(Frame::Body(ub), pu, -e * tension);
                self.apply(Frame::Body(lb), pl, e * tension);
            }
        }
        // Facets
        let d_fac = self.p.facets.damping_s_per_m;
        for i in 0..self.facets.len() {
            let f = &self.facets[i];
            let j = f.level;
            let (pl, pu, e, l, rate) = self.line(j, f.lo_p, j + 1, f.up_p);
            let f_el = self.facet_elastic(l);
            if f_el > 0.0 {
                let tension = self.damped(f_el, d_fac, rate);
                self.apply(Frame::Body(j + 1), pu, -e * tension);
                self.apply(Frame::Body(j), pl, e * tension);
            }
        }
        // MTUs
        let diss = self.damping;
        for i in 0..self.mtus.len() {
            let (o_b, o_p, i_b, i_p) = {
                let m = &self.mtus[i];
                (m.o_b, m.o_p, m.i_b, m.i_p)
            };
            let (pl, pu, e, l, rate) = self.line(o_b, o_p, i_b, i_p);
            let tension = match advance {
                Some(h) => self.mtus[i].mtu.step(l, rate, h, diss).force_n,
                None => self.mtus[i].mtu.force_now(l, rate, diss),
            };
            self.apply(Frame::Body(i_b), pu, -e * tension);
            self.apply(Frame::Body(o_b), pl, e * tension);
        }
        // Contacts
        let cp = self.p.contacts;
        for i in 0..self.normals.len() {
            let c = self.normals[i].clone();
            let (pw, vp) = self.point(c.pt_frame, c.pt_local);
            let (qw, _) = self.point(c.pl_frame, c.pl_point);
            let n = self.dir(c.pl_frame, c.pl_normal);
            let vq = self.frame_velocity_at(c.pl_frame, pw);
            let vrel = vp - vq;
            let pen = -(pw - qw).dot(n);
            let mut fn_ = 0.0;
            if pen > 0.0 {
                let f_el = cp.normal_k_n_per_m * pen;
                fn_ = self.damped(f_el, cp.damping_s_per_m, -vrel.dot(n));
            }
            let t = V2::new(-n.y, n.x);
            let mut force = n * fn_;
            if self.friction {
                let anchor_w = self.point(c.pl_frame, c.stick.anchor).0;
                let s = (pw - anchor_w).dot(t);
                let vt = vrel.dot(t);
                let (ft, stick) = friction_1d(s, vt, fn_, &cp, c.stick.sticking);
                force += t * ft;
                if advance.is_some() {
                    let new_anchor_w = pw - t * stick.1;
                    self.normals[i].stick = Stick {
                        sticking: stick.0,
                        anchor: self.to_frame(c.pl_frame, new_anchor_w),
                    };
                }
            } else if advance.is_some() {
                self.normals[i].stick.anchor = self.to_frame(c.pl_frame, pw);
            }
            self.apply(c.pt_frame, pw, force);
            self.apply(c.pl_frame, pw, -force);
        }
        for i in 0..self.supports.len() {
            let c = self.supports[i].clone();
            let (pw, vp) = self.point(Frame::Body(c.body), c.local);
            if !self.friction {
                if advance.is_some() {
                    self.supports[i].stick.anchor = self.to_frame(c.surface, pw);
                }
                continue;
            }
            let vq = self.frame_velocity_at(c.surface, pw);
            let anchor_w = self.point(c.surface, c.stick.anchor).0;
            let s = pw - anchor_w;
            let vrel = vp - vq;
            let (f, sticking, s_new) = friction_2d(s, vrel, c.normal_n, &cp, c.stick.sticking);
            if advance.is_some() {
                self.supports[i].stick = Stick {
                    sticking,
                    anchor: self.to_frame(c.surface, pw - s_new),
                };
            }
            self.apply(Frame::Body(c.body), pw, f);
            self.apply(c.surface, pw, -f);
        }
        // The investigator's hands: a push at S at right angles to A-S, torque about A.
        if self.hand != Hand::Off {
            let deg = 180.0 / core::f64::consts::PI;
            if let (Hand::Guide { angle_a_deg }, Some(h)) = (self.hand, advance) {
                let step = HAND_GUIDE_VELOCITY_DEG_S * h;
                let d = (angle_a_deg - self.hand_aim.0).clamp(-step, step);
                self.hand_aim = (self.hand_aim.0 + d, d / h);
            }
            let (aim, aim_v) = self.hand_aim;
            let tau = self
                .hand
                .torque_nm(self.q[0] * deg, self.qd[0] * deg, aim, aim_v);
            let k = &self.kin;
            let r = k.s - k.a;
            let push = V2::new(-r.y, r.x) * (tau / r.dot(r));
            let s_point = k.s;
            self.apply(Frame::Table, s_point, push);
        }
        // Accelerations of the bodies.
        for i in 0..NB {
            self.acc[i] = self.force[i] * (1.0 / self.mass[i]);
            self.alpha[i] = self.torque[i] / self.inertia[i];
        }
        // Machine: M qdd = Q + tau - bias.
        let (m, bias) = self.machine_mass_bias();
        let (fa, fb) = self.gear_friction();
        let rhs = [
            self.qgen[0] + self.drives[0].torque - fa - bias[0] + self.end_stop_torque_a(),
            self.qgen[1] + self.drives[1].torque - fb - bias[1],
            self.qgen[2] - bias[2],
        ];
        self.qdd = solve3(&m, rhs);
    }

    /// Torque of axis A's end stops on the lever, N m: a buffer spring beyond a stop (and its
    /// damper while compressed, if dissipation is on); zero inside the range.
    fn end_stop_torque_a(&self) -> f64 {
        let mc = &self.p.machine;
        let deg = core::f64::consts::PI / 180.0;
        let [lo, hi] = mc.end_stop_a_deg.map(|a| a * deg);
        let q = self.q[0];
        let into = if q < lo {
            lo - q
        } else if q > hi {
            hi - q
        } else {
            return 0.0;
        };
        let damping = if self.damping {
            mc.end_stop_damping_nms_per_rad * self.qd[0]
        } else {
            0.0
        };
        mc.end_stop_stiffness_nm_per_rad * into - damping
    }

    /// Viscous gear friction of drives A and B at the current velocities, N m.
    fn gear_friction(&self) -> (f64, f64) {
        if !self.friction {
            return (0.0, 0.0);
        }
        let mc = &self.p.machine;
        (
            mc.gear_viscous_a_nms_per_rad * self.qd[0],
            mc.gear_viscous_b_nms_per_rad * self.qd[1],
        )
    }

    /// Mass matrix of the machine chain (with drive inertias) and the velocity-product terms.
    fn machine_mass_bias(&self) -> ([[f64; 3]; 3], [f64; 3]) {
        let k = &self.kin;
        let mc = &self.p.machine;
        let t0 = self.q[0];
        let t1 = t0 + self.q[1];
        let (st, ct) = k.sc_t;
        // (mass, inertia, COM, link index)
        let c_ab = k.a + V2::unit(t0) * (0.5 * self.ab);
        let c_bs = k.b + V2::unit(t1) * (0.5 * self.bs);
        let c_t = k.s + xz(mc.table_com_m).rot(st, ct);
        let bodies = [
            (
                mc.ab_mass_kg,
                mc.ab_mass_kg * self.ab * self.ab / 12.0,
                c_ab,
                0usize,
            ),
            (
                mc.bs_mass_kg,
                mc.bs_mass_kg * self.bs * self.bs / 12.0,
                c_bs,
                1usize,
            ),
            (mc.table_mass_kg, mc.table_inertia_kgm2, c_t, 2usize),
        ];
        let pivots = [k.a, k.b, k.s];
        let mut m = [[0.0; 3]; 3];
        let mut bias = [0.0; 3];
        for (mass, inertia, c, link) in bodies {
            let mut jv = [V2::ZERO; 3];
            for (i, jvi) in jv.iter_mut().enumerate().take(link + 1) {
                *jvi = (c - pivots[i]).perp_scaled(1.0);
            }
            // Velocity-product acceleration of the COM: -sum omega_k^2 * segment_k.
            let mut h = V2::ZERO;
            for seg in 0..=link {
                let from = pivots[seg];
                let to = if seg == link { c } else { pivots[seg + 1] };
                h -= (to - from) * (k.om[seg] * k.om[seg]);
            }
            for i in 0..=link {
                for j in 0..=link {
                    m[i][j] += mass * jv[i].dot(jv[j]) + inertia;
                }
                bias[i] += mass * jv[i].dot(h);
            }
        }
        m[0][0] += mc.drive_inertia_a_kgm2;
        m[1][1] += mc.drive_inertia_b_kgm2;
        (m, bias)
    }

    fn update_outputs(&mut self) {
        let rad = 180.0 / core::f64::consts::PI;
        let k = self.kin;
        let mc = &self.p.machine;
        let fric = self.gear_friction();
        let mut o = PlantOutputs {
            time_s: self.time_s,
            motor_torque_a_nm: self.drives[0].torque,
            motor_torque_b_nm: self.drives[1].torque,
            torque_a_nm: self.drives[0].torque - fric.0 - mc.drive_inertia_a_kgm2 * self.qdd[0],
            torque_b_nm: self.drives[1].torque - fric.1 - mc.drive_inertia_b_kgm2 * self.qdd[1],
            angle_a_deg: self.q[0] * rad,
            angle_b_deg: self.q[1] * rad,
            angle_s_deg: self.q[2] * rad,
            angle_as_deg: (k.s - k.a).y.atan2((k.s - k.a).x) * rad,
            velocity_a_deg_s: self.qd[0] * rad,
            velocity_b_deg_s: self.qd[1] * rad,
            velocity_s_deg_s: self.qd[2] * rad,
            lumbar_angle_deg: (self.th[5] - self.th[1]) * rad,
            l45_angle_deg: (self.th[2] - self.th[1]) * rad,
            ..PlantOutputs::default()
        };
        // L4/5 cut: torque on the lower part (pelvis..L5) about the joint centre.
        let j = L45;
        let (f_u, _m_u, m_l, pu, pl, axial, shear) = self.ivd_force(j);
        let c = (pu + pl) * 0.5;
        let below = |b: usize| b <= j;
        o.l45_torque_ivd_nm = (pl - c).cross(-f_u) + m_l;
        o.l45_ivd_compression_n = axial;
        o.l45_ivd_shear_n = shear;
        let d_lig = self.p.ligaments.damping_s_per_m;
        let mut lig = [LigamentOutput::default(); 5];
        let mut m_lig = 0.0;
        for t in &self.threads {
            if !below(t.lo_b) || below(t.up_b) {
                continue;
            }
            let (pl, _pu, e, l, rate) = self.line(t.lo_b, t.lo_p, t.up_b, t.up_p);
            let f_el = Self::ligament_elastic(t, l);
            let tension = if f_el > 0.0 {
                self.damped(f_el, d_lig, rate)
            } else {
                0.0
            };
            m_lig += (pl - c).cross(e * tension);
            let g = &mut lig[t.group];
            g.force_n += tension;
            g.max_force_over_fb = g.max_force_over_fb.max(f_el / (t.fb * t.scale));
            if t.middle {
                g.strain = (l - t.rest) / t.rest;
            }
        }
        o.l45_ligaments = lig;
        o.l45_torque_ligament_nm = m_lig;
        let d_fac = self.p.facets.damping_s_per_m;
        let mut m_fac = 0.0;
        for f in self.facets.iter().filter(|f| f.level == j) {
            let (pl, _pu, e, l, rate) = self.line(j, f.lo_p, j + 1, f.up_p);
            let f_el = self.facet_elastic(l);
            let tension = if f_el > 0.0 {
                self.damped(f_el, d_fac, rate)
            } else {
                0.0
            };
            m_fac += (pl - c).cross(e * tension);
        }
        o.l45_torque_facet_nm = m_fac;
        let mut m_mtu = 0.0;
        for m in &self.mtus {
            let (lo, hi, lo_b) = if m.o_b < m.i_b {
                (m.o_b, m.i_b, true)
            } else {
                (m.i_b, m.o_b, false)
            };
            if !below(lo) || below(hi) {
                continue;
            }
            let (pl, pu, e, l, rate) = self.line(m.o_b, m.o_p, m.i_b, m.i_p);
            let tension = m.mtu.force_now(l, rate, self.damping);
            // Force on the lower part acts at its attachment, toward the other end.
            m_mtu += if lo_b {
                (pl - c).cross(e * tension)
            } else {
                (pu - c).cross(-e * tension)
            };
        }
        o.l45_torque_mtu_nm = m_mtu;
        o.l45_torque_nm = o.l45_torque_ivd_nm + m_lig + m_fac + m_mtu;
        self.out = o;
    }

    /// Mechanical energy: kinetic energy of bodies, machine and drive rotors plus the elastic energy
    /// of discs, ligaments, facets, contact normals and the MTUs' SEEs, J. Meaningful as a
    /// conserved quantity only with damping and friction off (the CE is then locked).
    pub fn mechanical_energy_j(&self) -> f64 {
        let mut e = 0.0;
        for i in 0..NB {
            e += 0.5 * self.mass[i] * self.vel[i].dot(self.vel[i])
                + 0.5 * self.inertia[i] * self.om[i] * self.om[i];
        }
        let (m, _) = self.machine_mass_bias();
        for i in 0..3 {
            for j in 0..3 {
                e += 0.5 * self.qd[i] * m[i][j] * self.qd[j];
            }
        }
        for j in 0..NJ {
            e += self.ivd_energy(j);
        }
        for t in &self.threads {
            let (_, _, _, l, _) = self.line(t.lo_b, t.lo_p, t.up_b, t.up_p);
            e += Self::ligament_energy(t, l);
        }
        let fp = &self.p.facets;
        for f in &self.facets {
            let (_, _, _, l, _) = self.line(f.level, f.lo_p, f.level + 1, f.up_p);
            let d = l - fp.rest_length_m;
            if d > 0.0 {
                e += f64::from(fp.per_level) * fp.coefficient * d.powf(fp.exponent + 1.0)
                    / (fp.exponent + 1.0);
            }
        }
        for m in &self.mtus {
            let (_, _, _, l, _) = self.line(m.o_b, m.o_p, m.i_b, m.i_p);
            e += m.mtu.energy_j(l);
        }
        let k = self.p.contacts.normal_k_n_per_m;
        for c in &self.normals {
            let (pw, _) = self.point(c.pt_frame, c.pt_local);
            let (qw, _) = self.point(c.pl_frame, c.pl_point);
            let n = self.dir(c.pl_frame, c.pl_normal);
            let pen = -(pw - qw).dot(n);
            if pen > 0.0 {
                e += 0.5 * k * pen * pen;
            }
        }
        e
    }

    /// Neutral-posture distances between the facet points of each level, m (diagnostics).
    pub fn facet_distances_m(&self) -> [f64; NJ] {
        let mut d = [0.0; NJ];
        for f in &self.facets {
            d[f.level] = self.line(f.level, f.lo_p, f.level + 1, f.up_p).3;
        }
        d
    }

    /// The machine's derived geometry (lever lengths, axis A), m.
    pub fn machine_geometry(&self) -> MachineGeometry {
        let k = &self.kin;
        let l45 = {
            let (pl, _) = self.point(Frame::Body(L45), self.ivds[L45].lo_p);
            let (pu, _) = self.point(Frame::Body(L45 + 1), self.ivds[L45].up_p);
            (pl + pu) * 0.5
        };
        MachineGeometry {
            axis_a_m: [k.a.x, k.a.y],
            ab_m: self.ab,
            bs_m: self.bs,
            as_m: (k.s - k.a).norm(),
            s_m: [k.s.x, k.s.y],
            l45_centre_m: [l45.x, l45.y],
        }
    }

    /// How far each level's lower facet point was moved from table 4 to be just slack, m.
    pub fn facet_shift_m(&self) -> [f64; NJ] {
        self.facet_shift_m
    }

    /// Joint angles (upper minus lower midline) of L5/S1 .. T12/L1, deg.
    pub fn joint_angles_deg(&self) -> [f64; NJ] {
        let rad = 180.0 / core::f64::consts::PI;
        core::array::from_fn(|j| (self.th[j + 1] - self.th[j]) * rad)
    }
}

fn velocity_loop(
    st: &mut DriveState,
    dp: &DriveParams,
    w_ref: f64,
    w: f64,
    limit: f64,
    h: f64,
) -> f64 {
    let e = w_ref - w;
    let raw = dp.kp_velocity_nms_per_rad * e + dp.ki_velocity_nm_per_rad * (st.integral + e * h);
    if raw.abs() < limit {
        st.integral += e * h; // anti-windup: integrate only when not saturated
    }
    let tau = dp.kp_velocity_nms_per_rad * e + dp.ki_velocity_nm_per_rad * st.integral;
    if tau.is_finite() {
        tau.clamp(-limit, limit)
    } else {
        0.0
    }
}

/// 1-D stick-slip: returns (tangential force on the point, (sticking, spring displacement)).
#[inline]
fn friction_1d(
    s: f64,
    v: f64,
    n: f64,
    cp: &super::params::ContactParams,
    sticking: bool,
) -> (f64, (bool, f64)) {
    if n <= 0.0 {
        return (0.0, (true, 0.0));
    }
    let k = cp.stick_k_n_per_m;
    let c = cp.stick_damping_s_per_m * n;
    let mut stick = sticking;
    let mut s = s;
    if stick && (k * s + c * v).abs() > cp.mu_static * n {
        stick = false;
    }
    if !stick {
        if v.abs() < cp.v_crit_m_per_s && (k * s).abs() <= cp.mu_static * n {
            stick = true;
        } else if (k * s).abs() > cp.mu_kinetic * n {
            s = s.signum() * cp.mu_kinetic * n / k;
        }
    }
    let f = if stick { -k * s - c * v } else { -k * s };
    (f, (stick, s))
}

/// 2-D stick-slip for an out-of-plane support: (force on the point, sticking, spring displacement).
#[inline]
fn friction_2d(
    s: V2,
    v: V2,
    n: f64,
    cp: &super::params::ContactParams,
    sticking: bool,
) -> (V2, bool, V2) {
    let k = cp.stick_k_n_per_m;
    let c = cp.stick_damping_s_per_m * n;
    let mut stick = sticking;
    let mut s = s;
    let fs = k * s.norm();
    if stick && (s * k + v * c).norm() > cp.mu_static * n {
        stick = false;
    }
    if !stick {
        if v.norm() < cp.v_crit_m_per_s && fs <= cp.mu_static * n {
            stick = true;
        } else if fs > cp.mu_kinetic * n {
            s = s * (cp.mu_kinetic * n / fs);
        }
    }
    let f = if stick { -(s * k + v * c) } else { -s * k };
    (f, stick, s)
}

/// Solve a symmetric positive-definite 3x3 system (Cholesky, no pivoting needed).
fn solve3(m: &[[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let l00 = m[0][0].sqrt();
    let l10 = m[1][0] / l00;
    let l20 = m[2][0] / l00;
    let l11 = (m[1][1] - l10 * l10).sqrt();
    let l21 = (m[2][1] - l20 * l10) / l11;
    let l22 = (m[2][2] - l20 * l20 - l21 * l21).sqrt();
    let y0 = b[0] / l00;
    let y1 = (b[1] - l10 * y0) / l11;
    let y2 = (b[2] - l20 * y0 - l21 * y1) / l22;
    let x2 = y2 / l22;
    let x1 = (y1 - l21 * x2) / l11;
    let x0 = (y0 - l10 * x1 - l20 * x2) / l00;
    [x0, x1, x2]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hold_b(p: &Plant) -> DriveCommand {
        DriveCommand {
            mode: DriveMode::Position {
                angle_deg: p.outputs().angle_b_deg,
            },
            max_torque_nm: 80.0,
        }
    }

    fn torque_a(t: f64) -> DriveCommand {
        DriveCommand {
            mode: DriveMode::Torque { torque_nm: t },
            max_torque_nm: 80.0,
        }
    }

    /// Settle 0.5 s, then a short ramp, at sub-step `h`.
    fn short_trial(h: f64) -> PlantOutputs {
        let mut p = PlantParams::default();
        p.integrator.max_substep_s = h;
        let mut plant = Plant::new(p).expect("default plant");
        let b = hold_b(&plant);
        for i in 0..100 {
            let t = i as f64 * 0.02;
            let tq = if t > 0.5 { 10.0 * (t - 0.5) } else { 0.0 };
            plant.step(&DriveCommands { a: torque_a(tq), b }, 0.02);
        }
        *plant.outputs()
    }

    #[test]
    fn initial_condition_is_the_neutral_posture() {
        let plant = Plant::new(PlantParams::default()).expect("default plant");
        let o = plant.outputs();
        assert!((o.lumbar_angle_deg - (-25.6)).abs() < 1e-9);
        assert!((o.l45_angle_deg - (-7.0)).abs() < 1e-9);
        assert!((o.angle_a_deg - (-50.0)).abs() < 1e-9);
        assert!((o.angle_as_deg - 10.0).abs() < 1e-9);
        assert!(
            o.l45_torque_ivd_nm.abs() < 1e-9,
            "IVD torque zero in neutral"
        );
        for g in o.l45_ligaments {
            assert!(
                g.force_n.abs() < 1e-9 && g.strain.abs() < 1e-9,
                "ligaments just slack: {g:?}"
            );
        }
        for d in plant.facet_distances_m() {
            assert!((d - 2e-3).abs() < 1e-12, "facets just slack");
        }
    }

    /// Both drives hold their position for 2 s with the given stimulation from 0.5 s on.
    fn hold_with(muscles: Option<(MuscleSet, f64)>) -> (PlantOutputs, Plant) {
        let mut plant = Plant::new(PlantParams::default()).expect("default plant");
        let hold = |p: &Plant| DriveCommands {
            a: DriveCommand {
                mode: DriveMode::Position {
                    angle_deg: p.outputs().angle_a_deg,
                },
                max_torque_nm: 80.0,
            },
            b: hold_b(p),
        };
        let cmd = hold(&plant);
        for i in 0..100 {
            if i == 25
                && let Some((set, u)) = muscles
            {
                plant.set_stimulation(set, u);
            }
            plant.step(&cmd, 0.02);
        }
        (*plant.outputs(), plant)
    }

    /// The stimulation input: active extensors pull the lumbar spine into lordosis and push the
    /// held machine (M_A rises, the MTU share of the L4/5 torque resists flexion more); active
    /// ventral muscles do the opposite.
    #[test]
    fn stimulation_of_the_dorsal_or_ventral_muscles() {
        let (rest, _) = hold_with(None);
        let (dorsal, plant) = hold_with(Some((MuscleSet::Dorsal, 0.3)));
        let (ventral, _) = hold_with(Some((MuscleSet::Ventral, 0.3)));
        assert!(rest.torque_a_nm.abs() < 3.0, "rest {}", rest.torque_a_nm);
        assert!(dorsal.torque_a_nm > 10.0, "dorsal {}", dorsal.torque_a_nm);
        assert!(dorsal.l45_torque_mtu_nm > rest.l45_torque_mtu_nm + 10.0);
        assert!(
            dorsal.lumbar_angle_deg < rest.lumbar_angle_deg - 1.0,
            "more lordosis"
        );
        assert!(ventral.l45_torque_mtu_nm < rest.l45_torque_mtu_nm - 1.0);
        assert_eq!(plant.stimulation(MuscleSet::Dorsal), 0.3);
        assert_eq!(plant.stimulation(MuscleSet::Ventral), 0.02, "untouched");
        assert!(plant.active_state(MuscleSet::Dorsal) > 0.5);
        assert!(plant.active_state(MuscleSet::Ventral) < 0.05);
    }

    #[test]
    fn deterministic_to_the_bit() {
        let a = short_trial(2.5e-4);
        let b = short_trial(2.5e-4);
        assert_eq!(a.lumbar_angle_deg.to_bits(), b.lumbar_angle_deg.to_bits());
        assert_eq!(a.l45_torque_nm.to_bits(), b.l45_torque_nm.to_bits());
        assert_eq!(a.torque_a_nm.to_bits(), b.torque_a_nm.to_bits());
    }

    #[test]
    fn integrator_converges_with_smaller_substeps() {
        let coarse = short_trial(2.5e-4);
        let fine = short_trial(1.25e-4);
        assert!(
            (coarse.lumbar_angle_deg - fine.lumbar_angle_deg).abs() < 0.05,
            "{coarse:?} vs {fine:?}"
        );
        assert!((coarse.angle_as_deg - fine.angle_as_deg).abs() < 0.05);
        assert!((coarse.l45_ivd_compression_n - fine.l45_ivd_compression_n).abs() < 2.0);
    }

    #[test]
    fn torque_mode_saturates_at_the_limit() {
        let mut plant = Plant::new(PlantParams::default()).expect("default plant");
        let b = hold_b(&plant);
        let a = DriveCommand {
            mode: DriveMode::Torque { torque_nm: 500.0 },
            max_torque_nm: 20.0,
        };
        let o = *plant.step(&DriveCommands { a, b }, 0.02);
        assert_eq!(o.motor_torque_a_nm, 20.0);
        let a = DriveCommand {
            mode: DriveMode::Torque {
                torque_nm: f64::NAN,
            },
            max_torque_nm: 20.0,
        };
        let o = *plant.step(&DriveCommands { a, b }, 0.02);
        assert_eq!(
            o.motor_torque_a_nm, 0.0,
            "a non-finite target gives no torque"
        );
        let a = DriveCommand {
            mode: DriveMode::Torque { torque_nm: 10.0 },
            max_torque_nm: f64::NAN,
        };
        let o = *plant.step(&DriveCommands { a, b }, 0.02);
        assert_eq!(
            o.motor_torque_a_nm, 0.0,
            "a non-finite limit gives no torque"
        );
        let a = DriveCommand {
            mode: DriveMode::Position {
                angle_deg: f64::INFINITY,
            },
            max_torque_nm: 80.0,
        };
        let o = *plant.step(&DriveCommands { a, b }, 0.02);
        assert!(o.motor_torque_a_nm.is_finite() && o.lumbar_angle_deg.is_finite());
    }

    #[test]
    fn free_drives_give_no_torque() {
        let mut plant = Plant::new(PlantParams::default()).expect("default plant");
        let free = DriveCommands {
            a: DriveCommand::FREE,
            b: DriveCommand::FREE,
        };
        for _ in 0..10 {
            let o = plant.step(&free, 0.02);
            assert_eq!(o.motor_torque_a_nm, 0.0);
            assert_eq!(o.motor_torque_b_nm, 0.0);
        }
    }

    /// Idle (drive A at zero torque, B holding): the investigator's hands move the table tens
    /// of degrees both ways, the gauge on the shaft does not see their push, and hands off the
    /// subject takes the table back towards where it rests.
    #[test]
    fn the_investigators_hands_move_the_table_in_idle() {
        let mut plant = Plant::new(PlantParams::default()).expect("default plant");
        let start = plant.settle(2.0).angle_a_deg;
        let idle = DriveCommands {
            a: DriveCommand {
                mode: DriveMode::Torque { torque_nm: 0.0 },
                max_torque_nm: 80.0,
            },
            b: hold_b(&plant),
        };
        // The gauge, on the motor shaft, reads only the drive's own inertia torque.
        let run = |plant: &mut Plant, hand: Hand, s: f64| {
            plant.set_hand(hand);
            for _ in 0..(s / 0.02) as usize {
                plant.step(&idle, 0.02);
            }
            (
                plant.outputs().angle_a_deg,
                plant.outputs().torque_a_nm.abs(),
            )
        };
        let (flexed, gauge) = run(
            &mut plant,
            Hand::Guide {
                angle_a_deg: start + 45.0,
            },
            6.0,
        );
        assert!(
            flexed - start > 20.0,
            "flexed only to {flexed} from {start}"
        );
        assert!(gauge < 0.2, "the gauge saw the hands at rest: {gauge} N m");
        let (extended, _) = run(
            &mut plant,
            Hand::Guide {
                angle_a_deg: start - 20.0,
            },
            6.0,
        );
        assert!(
            start - extended > 5.0,
            "extended only to {extended} from {start}"
        );
        let (pushed, _) = run(&mut plant, Hand::Torque { torque_nm: 15.0 }, 6.0);
        assert!(pushed - start > 10.0, "15 N m pushed only to {pushed}");
        let (released, _) = run(&mut plant, Hand::Off, 6.0);
        assert!(
            (released - start).abs() < (pushed - start).abs() / 2.0,
            "released at {released}, rest {start}, pushed {pushed}"
        );
        assert_eq!(
            Hand::Torque { torque_nm: 1e9 }.torque_nm(0.0, 0.0, 0.0, 0.0),
            HAND_MAX_TORQUE_NM
        );
        assert_eq!(
            Hand::Torque {
                torque_nm: f64::NAN
            }
            .torque_nm(0.0, 0.0, 0.0, 0.0),
            0.0
        );
    }

    #[test]
    fn position_mode_moves_to_and_holds_the_target() {
        let mut plant = Plant::new(PlantParams::default()).expect("default plant");
        let b = hold_b(&plant);
        let a = DriveCommand {
            mode: DriveMode::Position { angle_deg: -45.0 },
            max_torque_nm: 80.0,
        };
        for _ in 0..150 {
            plant.step(&DriveCommands { a, b }, 0.02);
        }
        let o = plant.outputs();
        assert!((o.angle_a_deg - (-45.0)).abs() < 0.2, "{o:?}");
        assert!(
            o.torque_a_nm > 0.5,
            "holding a flexed posture needs torque: {o:?}"
        );
    }

    #[test]
    fn velocity_mode_tracks_the_target() {
        let mut plant = Plant::new(PlantParams::default()).expect("default plant");
        let b = hold_b(&plant);
        let a = DriveCommand {
            mode: DriveMode::Velocity {
                velocity_deg_s: 5.0,
            },
            max_torque_nm: 80.0,
        };
        for _ in 0..50 {
            plant.step(&DriveCommands { a, b }, 0.02);
        }
        let o = plant.outputs();
        assert!((o.velocity_a_deg_s - 5.0).abs() < 0.5, "{o:?}");
    }

    #[test]
    fn cyclic_flexion_at_10_deg_s_is_stable_and_reversible() {
        let mut plant = Plant::new(PlantParams::default()).expect("default plant");
        let b = hold_b(&plant);
        let speed = |v: f64| DriveCommand {
            mode: DriveMode::Velocity { velocity_deg_s: v },
            max_torque_nm: 80.0,
        };
        let phi0 = plant.outputs().lumbar_angle_deg;
        let mut max_phi = f64::NEG_INFINITY;
        let mut max_torque: f64 = 0.0;
        for i in 0..400 {
            let v = if i < 200 { 10.0 } else { -10.0 };
            let o = *plant.step(&DriveCommands { a: speed(v), b }, 0.02);
            assert!(
                o.lumbar_angle_deg.is_finite() && o.torque_a_nm.is_finite(),
                "{o:?}"
            );
            max_phi = max_phi.max(o.lumbar_angle_deg);
            max_torque = max_torque.max(o.torque_a_nm.abs());
        }
        let o = plant.outputs();
        assert!(
            max_phi - phi0 > 10.0,
            "40 deg of lever flex the lumbar spine: {max_phi}"
        );
        assert!(
            max_torque < 80.0,
            "torque stays under the limit: {max_torque}"
        );
        assert!(
            (o.angle_a_deg - (-50.0)).abs() < 1.0,
            "back at the start: {o:?}"
        );
        assert!(
            (o.lumbar_angle_deg - phi0).abs() < 3.0,
            "lumbar angle returns: {o:?}"
        );
    }

    #[test]
    fn extension_torque_extends_through_the_belt() {
        let mut plant = Plant::new(PlantParams::default()).expect("default plant");
        let b = hold_b(&plant);
        let phi0 = plant.outputs().lumbar_angle_deg;
        for _ in 0..150 {
            plant.step(
                &DriveCommands {
                    a: torque_a(-10.0),
                    b,
                },
                0.02,
            );
        }
        let o = plant.outputs();
        assert!(
            o.lumbar_angle_deg.is_finite() && o.lumbar_angle_deg < phi0 - 1.0,
            "{o:?}"
        );
        assert!(o.l45_torque_nm < 0.0, "extension is resisted: {o:?}");
    }

    #[test]
    fn full_machine_torque_is_stable_for_every_subject() {
        for name in crate::physics::SUBJECTS {
            let mut plant = Plant::new(PlantParams::subject(name).expect("known")).expect("builds");
            let b = hold_b(&plant);
            let mut worst: f64 = 0.0;
            for i in 0..250 {
                let tq = (20.0 * i as f64 * 0.02).min(80.0);
                let o = *plant.step(&DriveCommands { a: torque_a(tq), b }, 0.02);
                assert!(o.lumbar_angle_deg.is_finite(), "{name}: {o:?}");
                worst = worst.max(o.l45_ivd_compression_n);
            }
            let o = plant.outputs();
            assert!(
                o.lumbar_angle_deg < 20.0 && worst < 5000.0,
                "{name}: {o:?} compression {worst}"
            );
            // Abuse: full extension torque as a step. Nothing limits extension like bone would
            // (the model is the paper's flexion model), but it must stay finite.
            let mut plant = Plant::new(PlantParams::subject(name).expect("known")).expect("builds");
            for _ in 0..150 {
                let o = *plant.step(
                    &DriveCommands {
                        a: torque_a(-80.0),
                        b,
                    },
                    0.02,
                );
                assert!(
                    o.lumbar_angle_deg.is_finite() && o.angle_a_deg.is_finite(),
                    "{name}: {o:?}"
                );
            }
        }
    }

    #[test]
    fn every_subject_settles_without_blowing_up() {
        for name in crate::physics::SUBJECTS {
            let p = PlantParams::subject(name).expect("known subject");
            let mut plant = Plant::new(p).expect("subject builds");
            let b = hold_b(&plant);
            for _ in 0..50 {
                plant.step(
                    &DriveCommands {
                        a: torque_a(0.0),
                        b,
                    },
                    0.02,
                );
            }
            let o = plant.outputs();
            assert!(
                o.lumbar_angle_deg.is_finite() && (-30.0..-20.0).contains(&o.lumbar_angle_deg),
                "{name}: {o:?}"
            );
        }
    }

    /// Driven hard into extension (-60 N m on axis A, the subject on the table), the lever comes
    /// to rest on the lower end stop's buffer, a few degrees into it, instead of swinging on;
    /// inside the range the stops do nothing.
    #[test]
    fn axis_a_comes_to_rest_on_its_end_stop() {
        let p = PlantParams::default();
        let [lo, _] = p.machine.end_stop_a_deg;
        let mut plant = Plant::new(p).expect("default plant");
        assert_eq!(plant.end_stop_torque_a(), 0.0, "inside the range");
        let b = hold_b(&plant);
        let mut lowest = f64::INFINITY;
        for _ in 0..200 {
            let o = plant.step(
                &DriveCommands {
                    a: torque_a(-60.0),
                    b,
                },
                0.02,
            );
            lowest = lowest.min(o.angle_a_deg);
        }
        let o = plant.outputs();
        assert!(
            lowest < lo,
            "the lever reached the stop: lowest {lowest} deg"
        );
        assert!(
            lowest > lo - 5.0,
            "the buffer holds it: lowest {lowest} deg"
        );
        assert!(o.velocity_a_deg_s.abs() < 1.0, "at rest: {o:?}");
        // At rest the buffer carries (part of, with the subject) the drive's torque.
        let held = plant.end_stop_torque_a();
        assert!(
            held > 0.0 && held <= 60.0 + 1e-6,
            "the buffer pushes back: {held} N m"
        );
    }

    #[test]
    fn bad_periods_are_ignored() {
        let mut plant = Plant::new(PlantParams::default()).expect("default plant");
        let free = DriveCommands {
            a: DriveCommand::FREE,
            b: DriveCommand::FREE,
        };
        let t0 = plant.time_s();
        plant.step(&free, f64::NAN);
        plant.step(&free, -1.0);
        assert_eq!(plant.time_s(), t0);
    }
}
