//! Rehearsal on the simulated plant: the operator's keys act as the investigator's hands on the
//! mobile table and as the subject's contraction (sect. 2.2), through the plant's
//! simulation-only control channel (`sim_plant::runner::control`, the lines `tbm-sim hand` and
//! `tbm-sim effort` send). The channel is a Unix socket of the plant's; on the machine there is
//! none, and real hands move the table.
//!
//! Pure: [`Rehearsal`] turns keys into [`PlantRequest`]s and keeps what the plant confirmed; the
//! shell sends the lines and hands the answers back.

/// How far one hand key moves the hands' guide target along axis A, deg.
pub const HAND_STEP_DEG: f64 = 2.0;

/// One request for the simulated plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantRequest {
    /// The hands guide the table towards this angle of axis A, deg (flexion +).
    Guide {
        /// The target, deg.
        angle_a_deg: f64,
    },
    /// Hands off the table.
    HandsOff,
    /// The subject contracts the back muscles at the submaximal level of the rehearsal.
    Contract,
    /// The subject relaxes.
    Relax,
}

impl PlantRequest {
    /// The control channel's request line.
    pub fn line(&self) -> String {
        match self {
            PlantRequest::Guide { angle_a_deg } => format!("hand angle_a_deg={angle_a_deg:.3}"),
            PlantRequest::HandsOff => "hand off".into(),
            PlantRequest::Contract => "effort submaximal".into(),
            PlantRequest::Relax => "effort off".into(),
        }
    }

    /// What it does, in the operator's words.
    pub fn words(&self) -> String {
        match self {
            PlantRequest::Guide { angle_a_deg } => {
                format!("hands guide the table to phi_A {angle_a_deg:.1} deg")
            }
            PlantRequest::HandsOff => "hands off the table".into(),
            PlantRequest::Contract => "the subject contracts the back muscles".into(),
            PlantRequest::Relax => "the subject relaxes".into(),
        }
    }
}

/// Where the plant's control channel stands, as the shell last found it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Channel {
    /// Not looked for yet.
    #[default]
    Unknown,
    /// The socket is there (its path, shown).
    Present(String),
    /// No socket at this path: no simulated plant of this instance (or it has no channel).
    Absent(String),
}

/// The hands and the subject's effort as the rehearsal keeps them.
#[derive(Debug, Clone, Default)]
pub struct Rehearsal {
    /// The plant's control channel.
    pub channel: Channel,
    /// The hands' guide target the plant confirmed, deg (`None`: hands off).
    pub guide_deg: Option<f64>,
    /// The guide target last asked for, deg (`None`: hands off asked); the next key steps on
    /// from it, so that keys pressed faster than the plant answers add up.
    pub asked_deg: Option<f64>,
    /// The contraction last asked for.
    pub asked_contracting: bool,
    /// The subject contracts (as the plant confirmed).
    pub contracting: bool,
}

impl Rehearsal {
    /// The channel can be used.
    pub fn available(&self) -> bool {
        matches!(self.channel, Channel::Present(_))
    }

    /// The request for a hand key: `direction` +1 flexes, -1 extends, one [`HAND_STEP_DEG`] from
    /// the guide target last asked for, or from `angle_a_deg` (phi_A now) when the hands are off.
    pub fn step(&self, direction: f64, angle_a_deg: f64) -> Option<PlantRequest> {
        let from = self
            .asked_deg
            .or(Some(angle_a_deg).filter(|a| a.is_finite()))?;
        let to = from + direction.signum() * HAND_STEP_DEG;
        to.is_finite()
            .then_some(PlantRequest::Guide { angle_a_deg: to })
    }

    /// `request` goes to the plant.
    pub fn requested(&mut self, request: PlantRequest) {
        match request {
            PlantRequest::Guide { angle_a_deg } => self.asked_deg = Some(angle_a_deg),
            PlantRequest::HandsOff => self.asked_deg = None,
            PlantRequest::Contract => self.asked_contracting = true,
            PlantRequest::Relax => self.asked_contracting = false,
        }
    }

    /// The hands are on the table or asked to be.
    pub fn hands_on(&self) -> bool {
        self.asked_deg.is_some() || self.guide_deg.is_some()
    }

    /// The subject contracts or is asked to.
    pub fn effort_on(&self) -> bool {
        self.asked_contracting || self.contracting
    }

    /// The effort key: contract when relaxed, relax when contracting.
    pub fn toggle_effort(&self) -> PlantRequest {
        if self.asked_contracting {
            PlantRequest::Relax
        } else {
            PlantRequest::Contract
        }
    }

    /// The plant's answer to `request` (`Err`: it refused, or the channel failed). Returns the
    /// message for the operator.
    pub fn answered(
        &mut self,
        request: PlantRequest,
        answer: Result<String, PlantError>,
    ) -> String {
        match answer {
            Ok(_) => {
                match request {
                    PlantRequest::Guide { angle_a_deg } => self.guide_deg = Some(angle_a_deg),
                    PlantRequest::HandsOff => self.guide_deg = None,
                    PlantRequest::Contract => self.contracting = true,
                    PlantRequest::Relax => self.contracting = false,
                }
                format!("rehearsal: {}", request.words())
            }
            Err(why) => {
                // The hands and the subject stay as the plant has them.
                if matches!(request, PlantRequest::Guide { .. } | PlantRequest::HandsOff) {
                    self.asked_deg = self.guide_deg;
                } else {
                    self.asked_contracting = self.contracting;
                }
                format!("rehearsal: not done ({}): {why}", request.words())
            }
        }
    }

    /// The hands and the subject, in words.
    pub fn status(&self) -> String {
        let hands = self.guide_deg.map_or("hands off".to_string(), |a| {
            format!("hands guide to {a:.1} deg")
        });
        let subject = if self.contracting {
            "subject CONTRACTS"
        } else {
            "subject relaxed"
        };
        format!("{hands}, {subject}")
    }
}

/// Why a rehearsal request was not carried out.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlantError {
    /// The plant refused it (its `error ...` answer).
    #[error("{0}")]
    Refused(String),
    /// The plant closed the channel without answering.
    #[error("the plant closed the channel without an answer")]
    NoAnswer,
    /// An answer that is neither `ok` nor `error`.
    #[error("unexpected answer {0:?}")]
    Unexpected(String),
    /// The control socket could not be used.
    #[error("control socket {path}: {reason}")]
    Channel {
        /// The socket.
        path: String,
        /// What failed.
        reason: String,
    },
    /// There is no control socket to ask.
    #[error("no control socket: the IPC root cannot be used")]
    NoSocket,
    /// The thread that carries the requests ended.
    #[error("the rehearsal thread ended")]
    WorkerGone,
}

/// The plant's answer line as a result: `ok ...` or the reason of an `error ...`.
pub fn parse_answer(line: &str) -> Result<String, PlantError> {
    let line = line.trim();
    if let Some(rest) = line.strip_prefix("ok") {
        Ok(rest.trim().to_string())
    } else if let Some(why) = line.strip_prefix("error") {
        Err(PlantError::Refused(why.trim().to_string()))
    } else if line.is_empty() {
        Err(PlantError::NoAnswer)
    } else {
        Err(PlantError::Unexpected(line.to_string()))
    }
}
