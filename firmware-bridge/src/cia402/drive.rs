//! The CiA 402 drive client: brings one drive from any state to Operation enabled (in a
//! confirmed mode of operation) or back to Switch on disabled, one controlword per cycle.
//!
//! Sans-IO: fed with the statusword (from the drive's TPDO), SDO results and `now`; gives the
//! controlword for this cycle's RPDO, SDO accesses to run (0x6060 write, 0x6061 read-back) and
//! events. Once a goal is reached and then left (a fault, a quick stop the drive made on its
//! own), the client does not chase it again: it commands disable voltage until the next
//! [`DriveClient::set_goal`], so no fault is reset and no drive re-enabled without a caller.

use crate::canopen::ObjectAddress;
use crate::canopen::QUEUE_CAPACITY;
use std::collections::VecDeque;
use std::time::Duration;

use super::mode::{MODES_OF_OPERATION, MODES_OF_OPERATION_DISPLAY, Mode};
use super::state::{Command, PowerState};
use super::words::{Controlword, Statusword};
use crate::canopen::sdo::{SdoDone, SdoError, SdoEvent, SdoOp};

/// Default time a step of the sequence may take before [`DriveEvent::Stuck`].
pub const DEFAULT_TRANSITION_TIMEOUT: Duration = Duration::from_secs(1);
/// Reads of 0x6061 before a differing mode is a [`DriveEvent::ModeMismatch`].
pub const MODE_READ_ATTEMPTS: u8 = 10;

/// Where the client takes the drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Goal {
    /// Switch on disabled: power stage off (a fault is reset on the way).
    Disabled,
    /// Operation enabled in the requested mode, read back from 0x6061.
    Enabled,
    /// Quick stop from Operation enabled; reached in Quick stop active, Switch on disabled or
    /// Fault (all without set-point following).
    QuickStop,
}

/// What the drive client saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveEvent {
    /// The power state changed (`from` is `None` for the first statusword).
    StateChanged {
        /// Before.
        from: Option<PowerState>,
        /// Now.
        to: PowerState,
    },
    /// The goal was reached.
    GoalReached(Goal),
    /// The drive left a goal it had reached; the client now commands disable voltage.
    GoalLost {
        /// The goal.
        goal: Goal,
        /// The state the drive is in.
        state: PowerState,
    },
    /// The drive entered Fault reaction active or Fault.
    Faulted,
    /// 0x6061 shows the requested mode.
    ModeConfirmed(Mode),
    /// 0x6061 kept showing another mode.
    ModeMismatch {
        /// Requested.
        requested: Mode,
        /// Shown by 0x6061.
        displayed: i8,
    },
    /// Writing 0x6060 or reading 0x6061 failed.
    ModeSdoFailed {
        /// The object.
        object: ObjectAddress,
        /// Why.
        error: SdoError,
    },
    /// No progress towards the goal within the transition timeout.
    Stuck {
        /// The goal.
        goal: Goal,
        /// The state the drive stays in.
        state: Option<PowerState>,
    },
    /// A statusword with no defined state pattern.
    UndefinedStatusword(u16),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ModeState {
    Unconfirmed,
    Writing,
    Reading { attempt: u8 },
    Confirmed,
    Failed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pursuit {
    /// Working towards the goal.
    Pursuing,
    /// Reached; holding it.
    Holding,
    /// Reached, then left: disable voltage until a new goal.
    Lost,
}

/// The command that moves `state` one transition towards `goal` (or holds it there). Each is
/// a transition of [`super::state::TRANSITIONS`] (tested), or a hold.
pub fn next_command(state: Option<PowerState>, goal: Goal, mode_confirmed: bool) -> Command {
    use PowerState as S;
    let Some(state) = state else {
        return Command::DisableVoltage;
    };
    match (goal, state) {
        (Goal::Enabled | Goal::Disabled, S::Fault) => Command::FaultReset,
        (_, S::NotReadyToSwitchOn | S::FaultReactionActive) => Command::DisableVoltage,
        (Goal::Enabled, S::SwitchOnDisabled) => Command::Shutdown,
        (Goal::Enabled, S::ReadyToSwitchOn) => Command::SwitchOn,
        (Goal::Enabled, S::SwitchedOn) if mode_confirmed => Command::EnableOperation,
        (Goal::Enabled, S::SwitchedOn) => Command::SwitchOn,
        (Goal::Enabled, S::OperationEnabled) => Command::EnableOperation,
        (Goal::Enabled, S::QuickStopActive) => Command::DisableVoltage,
        (Goal::Disabled, S::OperationEnabled) => Command::DISABLE_OPERATION,
        (Goal::Disabled, S::SwitchedOn) => Command::Shutdown,
        (Goal::Disabled, _) => Command::DisableVoltage,
        (Goal::QuickStop, S::OperationEnabled | S::QuickStopActive) => Command::QuickStop,
        (Goal::QuickStop, _) => Command::DisableVoltage,
    }
}

fn reached(goal: Goal, state: Option<PowerState>, mode_confirmed: bool) -> bool {
    use PowerState as S;
    match (goal, state) {
        (Goal::Enabled, Some(S::OperationEnabled)) => mode_confirmed,
        (Goal::Disabled, Some(S::SwitchOnDisabled)) => true,
        (Goal::QuickStop, Some(S::QuickStopActive | S::SwitchOnDisabled | S::Fault)) => true,
        _ => false,
    }
}

/// Drives one CiA 402 drive's power state machine.
#[derive(Debug, Clone)]
pub struct DriveClient {
    goal: Goal,
    pursuit: Pursuit,
    power: Option<PowerState>,
    last_statusword: Option<u16>,
    mode: Mode,
    mode_state: ModeState,
    sdo_out: VecDeque<SdoOp>,
    last_cw: Controlword,
    halt: bool,
    mode_bits: Controlword,
    timeout: Duration,
    /// Since when the client waits for the next state; `None` before the first goal or
    /// statusword, so a fresh client reports nothing stuck.
    progress_at: Option<Duration>,
    stuck_reported: bool,
    events: VecDeque<DriveEvent>,
}

impl DriveClient {
    /// A client aiming at [`Goal::Disabled`], to run `mode` when enabled.
    pub fn new(mode: Mode, transition_timeout: Duration) -> Self {
        Self {
            goal: Goal::Disabled,
            pursuit: Pursuit::Pursuing,
            power: None,
            last_statusword: None,
            mode,
            mode_state: ModeState::Unconfirmed,
            sdo_out: VecDeque::with_capacity(QUEUE_CAPACITY),
            last_cw: Controlword::empty(),
            halt: false,
            mode_bits: Controlword::empty(),
            timeout: transition_timeout,
            progress_at: None,
            stuck_reported: false,
            events: VecDeque::with_capacity(QUEUE_CAPACITY),
        }
    }

    /// The goal.
    pub fn goal(&self) -> Goal {
        self.goal
    }

    /// The power state from the last statusword.
    pub fn power_state(&self) -> Option<PowerState> {
        self.power
    }

    /// The mode, if 0x6061 confirmed it.
    pub fn confirmed_mode(&self) -> Option<Mode> {
        (self.mode_state == ModeState::Confirmed).then_some(self.mode)
    }

    /// Whether the goal is reached and held.
    pub fn is_reached(&self) -> bool {
        self.pursuit == Pursuit::Holding
    }

    /// Aim at `goal` from `now` on (also after the goal was lost).
    pub fn set_goal(&mut self, goal: Goal, now: Duration) {
        self.goal = goal;
        self.pursuit = Pursuit::Pursuing;
        self.progress_at = Some(now);
        self.stuck_reported = false;
        if goal == Goal::Enabled && self.mode_state == ModeState::Failed {
            self.mode_state = ModeState::Unconfirmed;
        }
        self.update();
    }

    /// Run `mode` (written to 0x6060 and read back before, or while, enabled).
    pub fn set_mode(&mut self, mode: Mode, now: Duration) {
        if mode != self.mode || self.mode_state == ModeState::Failed {
            self.mode = mode;
            if !matches!(
                self.mode_state,
                ModeState::Writing | ModeState::Reading { .. }
            ) {
                self.mode_state = ModeState::Unconfirmed;
            }
            if self.pursuit == Pursuit::Holding && self.goal == Goal::Enabled {
                self.pursuit = Pursuit::Pursuing;
                self.progress_at = Some(now);
            }
        }
        self.update();
    }

    /// The last statusword received (0x6041), if any.
    pub fn statusword(&self) -> Option<Statusword> {
        self.last_statusword.map(Statusword::from_bits_retain)
    }

    /// Set or clear the halt bit (8) while enabled.
    pub fn set_halt(&mut self, halt: bool) {
        self.halt = halt;
    }

    /// Mode-specific controlword bits (4, 5, 6, 9) to add while enabled; others are ignored.
    pub fn set_mode_bits(&mut self, bits: Controlword) {
        self.mode_bits = bits
            & (Controlword::MODE_4
                | Controlword::MODE_5
                | Controlword::MODE_6
                | Controlword::MODE_9);
    }

    /// Forget the drive's state (after it rebooted): the mode must be confirmed again.
    pub fn reset(&mut self, now: Duration) {
        self.power = None;
        self.last_statusword = None;
        self.mode_state = ModeState::Unconfirmed;
        self.sdo_out.clear();
        self.last_cw = Controlword::empty();
        self.pursuit = Pursuit::Pursuing;
        self.progress_at = Some(now);
        self.stuck_reported = false;
    }

    /// Feed the statusword (0x6041) received at `now`.
    pub fn handle_statusword(&mut self, statusword: u16, now: Duration) {
        let Some(state) = PowerState::from_statusword(Statusword::from_bits_retain(statusword))
        else {
            if self.last_statusword != Some(statusword) {
                self.events
                    .push_back(DriveEvent::UndefinedStatusword(statusword));
            }
            self.last_statusword = Some(statusword);
            return;
        };
        self.last_statusword = Some(statusword);
        if self.power != Some(state) {
            self.events.push_back(DriveEvent::StateChanged {
                from: self.power,
                to: state,
            });
            if matches!(state, PowerState::FaultReactionActive | PowerState::Fault)
                && !matches!(
                    self.power,
                    Some(PowerState::FaultReactionActive | PowerState::Fault)
                )
            {
                self.events.push_back(DriveEvent::Faulted);
            }
            self.power = Some(state);
            self.progress_at = Some(now);
            self.stuck_reported = false;
        }
        self.update();
    }

    /// Feed 0x6061 when it arrives in a PDO rather than by SDO.
    pub fn handle_mode_display(&mut self, displayed: i8, now: Duration) {
        if matches!(self.mode_state, ModeState::Reading { .. }) && displayed == self.mode.to_i8() {
            self.mode_state = ModeState::Confirmed;
            self.events.push_back(DriveEvent::ModeConfirmed(self.mode));
            self.progress_at = Some(now);
            self.update();
        }
    }

    /// Feed a finished SDO transfer of this drive; returns whether it was one of the client's
    /// (0x6060 / 0x6061 while it waits for one).
    pub fn handle_sdo(&mut self, event: &SdoEvent, now: Duration) -> bool {
        let mine = match (self.mode_state, event.object) {
            (
                ModeState::Writing,
                ObjectAddress {
                    index: MODES_OF_OPERATION,
                    sub: 0,
                },
            ) => {
                match &event.result {
                    Ok(_) => self.read_mode(0),
                    Err(e) => self.mode_failed(event.object, *e),
                }
                true
            }
            (
                ModeState::Reading { attempt },
                ObjectAddress {
                    index: MODES_OF_OPERATION_DISPLAY,
                    sub: 0,
                },
            ) => {
                match &event.result {
                    Ok(SdoDone::Read(data)) => {
                        let displayed = data.first().map_or(0, |b| *b as i8);
                        if displayed == self.mode.to_i8() {
                            self.mode_state = ModeState::Confirmed;
                            self.events.push_back(DriveEvent::ModeConfirmed(self.mode));
                            self.progress_at = Some(now);
                        } else if attempt + 1 < MODE_READ_ATTEMPTS {
                            self.read_mode(attempt + 1);
                        } else {
                            self.mode_state = ModeState::Failed;
                            self.events.push_back(DriveEvent::ModeMismatch {
                                requested: self.mode,
                                displayed,
                            });
                        }
                    }
                    Ok(SdoDone::Written) => self.read_mode(attempt),
                    Err(e) => self.mode_failed(event.object, *e),
                }
                true
            }
            _ => false,
        };
        self.update();
        mine
    }

    fn read_mode(&mut self, attempt: u8) {
        self.mode_state = ModeState::Reading { attempt };
        self.sdo_out.push_back(SdoOp::Read {
            object: ObjectAddress::new(MODES_OF_OPERATION_DISPLAY, 0),
        });
    }

    fn mode_failed(&mut self, object: ObjectAddress, error: SdoError) {
        self.mode_state = ModeState::Failed;
        self.events
            .push_back(DriveEvent::ModeSdoFailed { object, error });
    }

    /// Start the mode write when the goal needs it; follow reaching and losing the goal.
    fn update(&mut self) {
        if self.goal == Goal::Enabled
            && self.pursuit == Pursuit::Pursuing
            && self.mode_state == ModeState::Unconfirmed
        {
            self.mode_state = ModeState::Writing;
            self.sdo_out.push_back(SdoOp::Write {
                object: ObjectAddress::new(MODES_OF_OPERATION, 0),
                data: vec![self.mode.to_i8() as u8],
            });
        }
        let confirmed = self.mode_state == ModeState::Confirmed;
        let at_goal = reached(self.goal, self.power, confirmed);
        match self.pursuit {
            Pursuit::Pursuing if at_goal => {
                self.pursuit = Pursuit::Holding;
                self.events.push_back(DriveEvent::GoalReached(self.goal));
            }
            Pursuit::Holding if !at_goal => {
                // A mode change while enabled is pursued again; anything else is a loss.
                if self.goal == Goal::Enabled
                    && self.power == Some(PowerState::OperationEnabled)
                    && !confirmed
                {
                    self.pursuit = Pursuit::Pursuing;
                } else if let Some(state) = self.power {
                    self.pursuit = Pursuit::Lost;
                    self.events.push_back(DriveEvent::GoalLost {
                        goal: self.goal,
                        state,
                    });
                }
            }
            _ => {}
        }
    }

    /// The controlword for this cycle's RPDO. Call once per RPDO sent: the fault-reset edge is
    /// made across calls (bit 7 low, then high).
    pub fn controlword(&mut self) -> Controlword {
        let confirmed = self.mode_state == ModeState::Confirmed;
        let command = match self.pursuit {
            Pursuit::Lost => Command::DisableVoltage,
            Pursuit::Pursuing | Pursuit::Holding => next_command(self.power, self.goal, confirmed),
        };
        let mut cw = command.controlword();
        if command == Command::FaultReset && self.last_cw.contains(Controlword::FAULT_RESET) {
            cw = Command::DisableVoltage.controlword();
        }
        if command == Command::EnableOperation {
            cw |= self.mode_bits;
            if self.halt {
                cw |= Controlword::HALT;
            }
        }
        self.last_cw = cw;
        cw
    }

    /// The next SDO access to run on this drive (report its result to
    /// [`handle_sdo`](Self::handle_sdo)).
    #[must_use]
    pub fn poll_sdo(&mut self) -> Option<SdoOp> {
        self.sdo_out.pop_front()
    }

    /// The next event.
    #[must_use]
    pub fn poll_event(&mut self) -> Option<DriveEvent> {
        self.events.pop_front()
    }

    /// When the current step times out.
    pub fn poll_timeout(&self) -> Option<Duration> {
        let since = self.progress_at?;
        (self.pursuit == Pursuit::Pursuing && !self.stuck_reported)
            .then(|| since.saturating_add(self.timeout))
    }

    /// Check the step timeout at `now` (reported once per stall).
    pub fn handle_timeout(&mut self, now: Duration) {
        if let Some(deadline) = self.poll_timeout()
            && now >= deadline
        {
            self.stuck_reported = true;
            self.events.push_back(DriveEvent::Stuck {
                goal: self.goal,
                state: self.power,
            });
        }
    }
}
