//! The paper's published figures the plant is judged against, each with its place.

/// The eq. (2) figures of one characteristic, as table 10 prints them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eq2Figures {
    /// C, N m deg^-nu.
    pub c: f64,
    /// phi_TP, deg.
    pub phi_tp_deg: f64,
    /// nu.
    pub nu: f64,
    /// M_TP, N m.
    pub m_tp_nm: f64,
    /// k_TP, N m/deg.
    pub k_tp: f64,
    /// k_lin, N m/deg.
    pub k_lin: f64,
    /// k_TP+5, N m/deg.
    pub k_tp_plus5: f64,
    /// k_TP+15, N m/deg.
    pub k_tp_plus15: f64,
    /// k_M0, N m/deg.
    pub k_m0: f64,
    /// phi_M0, deg.
    pub phi_m0_deg: f64,
}

/// Table 10, right (reduced ligament and muscle stiffnesses): the whole L4/5 characteristic.
pub const TABLE10_NET: Eq2Figures = Eq2Figures {
    c: 0.64,
    phi_tp_deg: -23.4,
    nu: 1.25,
    m_tp_nm: 0.2,
    k_tp: 0.00,
    k_lin: 1.26,
    k_tp_plus5: 1.19,
    k_tp_plus15: 1.57,
    k_m0: 0.44,
    phi_m0_deg: -23.3,
};

/// Table 10, right: k_TP+5 and k_TP+15 of each structure's share, N m/deg, in the order MTUs,
/// LIGs, IVDs, FACs.
pub const TABLE10_SHARES: [(&str, f64, f64); 4] = [
    ("MTUs", 0.36, 0.47),
    ("LIGs", 0.49, 0.67),
    ("IVDs", 0.32, 0.35),
    ("FACs", 0.06, 0.07),
];

/// Table 9: median phi_M0 of the flexion and the extension branch, females and males, deg.
/// The extension branch lies at reduced lordosis (sect. 3.1.3: by 6.5 deg in females, 8 deg in
/// males on average).
pub const TABLE9_PHI_M0_DEG: [(&str, f64, f64); 2] =
    [("females", -19.90, -13.45), ("males", -8.32, 0.17)];

/// The hysteresis of table 9: phi_M0 of the extension branch minus that of the flexion branch,
/// the females' and the males' medians, deg (6.45 and 8.49).
pub fn table9_phi_m0_shift_deg() -> (f64, f64) {
    let [(_, ff, fe), (_, mf, me)] = TABLE9_PHI_M0_DEG;
    (fe - ff, me - mf)
}

/// Final phi_AS of the ramp simulation, deg (sect. 2.5.12: "about 60").
pub const RAMP_FINAL_PHI_AS_DEG: f64 = 60.0;
