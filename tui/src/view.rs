//! Rendering, pure: [`draw`] paints an [`App`] into a ratatui [`Frame`]. Every state is also
//! said in words or symbols (`TRIPPED`, `[!]`, `stale`), so the screen reads without colour.

use firmware_bridge::busmap::NodeRole;
use protocols::protocol::ProtocolSpec;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Clear, Paragraph, Wrap};
use safety::{Axis, TORQUE_A_HARD_MAX_NM};

use super::app::{App, Link, Screen};
use super::field_edit::{CheckedForm, Edit};
use super::history::phase;
use super::plot::{Plot, Series, axis_label};
use super::trials::quantity_label;
use analysis::subjects::SUBJECTS_FILE;
use ipc::LoopTiming;
use ipc::{ConnectionState, DrivePower, LiveState, SafetyLevel};

/// The window of the torque-over-time chart, s.
pub const TORQUE_TIME_WINDOW_S: f64 = 10.0;

/// A heartbeat older than this is shown with `[!]`, ms.
pub const HEARTBEAT_LATE_MS: u32 = 200;

fn bold() -> Style {
    Style::new().add_modifier(Modifier::BOLD)
}

fn alarm() -> Style {
    Style::new()
        .fg(Color::White)
        .bg(Color::Red)
        .add_modifier(Modifier::BOLD | Modifier::REVERSED)
}

fn caution() -> Style {
    Style::new()
        .fg(Color::Yellow)
        .add_modifier(Modifier::BOLD | Modifier::REVERSED)
}

fn dim() -> Style {
    Style::new().add_modifier(Modifier::DIM)
}

/// A value with `prec` decimals, or `stale` for NaN / infinite.
pub fn value(v: f64, prec: usize) -> String {
    if v.is_finite() {
        format!("{v:.prec$}")
    } else {
        "stale".into()
    }
}

fn heartbeat(ms: u32) -> String {
    match ms {
        u32::MAX => "never[!]".into(),
        m if m > HEARTBEAT_LATE_MS => format!("{m}ms[!]"),
        m => format!("{m}ms"),
    }
}

fn drive_status(power: Option<DrivePower>) -> &'static str {
    match power {
        Some(DrivePower::Disabled) => "disabled",
        Some(DrivePower::Enabled) => "enabled",
        Some(DrivePower::QuickStop) => "QUICKSTOP",
        Some(DrivePower::Fault) => "FAULT[!]",
        None => "unknown",
    }
}

/// A node's NMT state from its heartbeat byte, short; upper case when PDOs do not flow.
fn nmt(b: u8) -> &'static str {
    match b {
        0x05 => "op",
        0x7F => "PREOP",
        0x04 => "STOP",
        0x00 => "boot",
        _ => "?",
    }
}

fn connection(state: Option<ConnectionState>) -> &'static str {
    match state {
        Some(ConnectionState::Booting) => "booting",
        Some(ConnectionState::Configuring) => "configuring",
        Some(ConnectionState::Ready) => "ready",
        Some(ConnectionState::Failed) => "FAILED[!]",
        None => "unknown",
    }
}

/// The safety state in words.
pub fn safety_word(level: Option<SafetyLevel>) -> &'static str {
    match level {
        Some(SafetyLevel::Armed) => "ARMED",
        Some(SafetyLevel::Warning) => "[~] WARNING",
        Some(SafetyLevel::Tripped) => "[!] TRIPPED",
        None => "[?] UNKNOWN",
    }
}

/// Paint the whole UI.
pub fn draw(frame: &mut Frame, app: &App) {
    let message_rows = footer_message_rows(app, frame.area().width);
    let [status, tabs, body, footer] = Layout::vertical([
        Constraint::Length(4),
        Constraint::Length(1),
        Constraint::Min(3),
        Constraint::Length(message_rows + 1),
    ])
    .areas(frame.area());
    draw_status(frame, status, app);
    draw_tabs(frame, tabs, app);
    match app.screen {
        Screen::Live if app.chart_full => draw_characteristic(frame, body, app, true),
        Screen::Live => draw_live(frame, body, app),
        Screen::Setup => draw_setup(frame, body, app),
        Screen::Protocol => draw_protocol(frame, body, app),
        Screen::Confirm => draw_confirm(frame, body, app),
        Screen::Limits => draw_limits(frame, body, app),
        Screen::Subject => draw_subject(frame, body, app),
        Screen::Trials => draw_trials(frame, body, app),
        Screen::Log => draw_log(frame, body, app),
    }
    draw_footer(frame, footer, app);
    if app.help {
        draw_help(frame, body);
    }
}

fn draw_status(frame: &mut Frame, area: Rect, app: &App) {
    let stale = app.state_stale();
    let mut lines = Vec::new();
    match app.latest() {
        Some(s) => {
            let plant = if s.simulated == 1 {
                " SIMULATED PLANT "
            } else {
                " HARDWARE "
            };
            lines.push(Line::from(vec![
                Span::styled(plant, bold().add_modifier(Modifier::REVERSED)),
                Span::raw(format!(
                    " bus {}  tbm {} {}  cycle {}  t {:.1} s",
                    or_dash(s.bus.as_str()),
                    app.instance,
                    connection(s.connection_state()),
                    s.cycle,
                    s.t_s
                )),
            ]));
            let hb = |role| s.heartbeat_age_ms_of(role);
            lines.push(Line::raw(format!(
                "drive A {} {}  drive B {} {}  sensor {} {}  instr {}",
                drive_status(s.drive_power()[Axis::A]),
                heartbeat(hb(NodeRole::DriveA)),
                drive_status(s.drive_power()[Axis::B]),
                heartbeat(hb(NodeRole::DriveB)),
                nmt(s.nmt_state_of(NodeRole::Sensor)),
                heartbeat(hb(NodeRole::Sensor)),
                // The instrument node is optional (simulated plant only): none is no fault.
                if hb(NodeRole::Instrument) == u32::MAX {
                    "none".to_string()
                } else {
                    format!(
                        "{} {}",
                        nmt(s.nmt_state_of(NodeRole::Instrument)),
                        heartbeat(hb(NodeRole::Instrument))
                    )
                },
            )));
            let safety_style = match s.safety_level() {
                Some(SafetyLevel::Armed) => bold(),
                Some(SafetyLevel::Warning) => caution(),
                _ => alarm(),
            };
            lines.push(Line::from(vec![
                Span::raw("SAFETY "),
                Span::styled(format!(" {} ", safety_word(s.safety_level())), safety_style),
                Span::raw(format!(
                    "  loop: {} incomplete {}  {}",
                    loop_timing(s),
                    s.incomplete_cycles,
                    link_text(&app.link)
                )),
            ]));
        }
        None => {
            lines.push(Line::from(vec![
                Span::styled(" PLANT UNKNOWN ", bold().add_modifier(Modifier::REVERSED)),
                Span::raw(format!(" no live data from tbm {}", app.instance)),
            ]));
            lines.push(Line::raw("nodes: unknown"));
            lines.push(Line::from(vec![
                Span::raw("SAFETY "),
                Span::styled(" [?] UNKNOWN ", caution()),
                Span::raw(format!("  {}", link_text(&app.link))),
            ]));
        }
    }
    lines.push(banner(app, stale, usize::from(area.width)));
    frame.render_widget(Paragraph::new(lines), area);
}

/// The loop's timing in the status bar: overruns exist in real time only (lock-step time is
/// virtual, so none is counted there, and the bar says so).
fn loop_timing(s: &LiveState) -> String {
    match LoopTiming::from_code(s.timing) {
        Some(t @ (LoopTiming::LockStep | LoopTiming::PacedLockStep)) => t.name().to_string(),
        Some(LoopTiming::RealTime) | None => format!("overruns {}", s.overruns),
    }
}

fn link_text(link: &Link) -> String {
    match link {
        Link::Answering => "controller: answering".into(),
        // The reason is in the event log (F6): the status line keeps to 80 columns.
        Link::NotAnswering(_) => "controller: [!] NO ANSWER".into(),
        Link::Connecting(_) => "controller: [!] NOT CONNECTED".into(),
    }
}

fn banner(app: &App, stale: bool, width: usize) -> Line<'static> {
    if let Some(s) = app.latest()
        && s.is_tripped()
    {
        let (cause, at) = match app.trip() {
            Some(t) if t.before_attach => (t.cause.clone(), format!("seen at cycle {}", t.cycle)),
            Some(t) => (t.cause.clone(), format!("at cycle {}", t.cycle)),
            None => (
                s.trip_cause.as_str().to_string(),
                format!("cycle {}", s.cycle),
            ),
        };
        let cause = if cause.is_empty() {
            "cause not given".to_string()
        } else {
            cause
        };
        let long = format!("[!] TRIPPED {at}: {cause} -- A: acknowledge once cleared");
        let text = if long.chars().count() <= width {
            long
        } else {
            format!("[!] TRIPPED {at}: {cause}")
        };
        return Line::styled(text, alarm());
    }
    if stale {
        let text = match app.state_age_s() {
            Some(age) => {
                format!("[?] NO LIVE DATA for {age:.1} s: values are stale -- is tbm running?")
            }
            None => format!(
                "[?] NO CONTROLLER: no live data from tbm {} yet -- is it running?",
                app.instance
            ),
        };
        return Line::styled(text, caution());
    }
    if let Some(s) = app.latest()
        && s.safety_level() == Some(SafetyLevel::Warning)
    {
        return Line::styled(
            format!(
                "[~] WARNING: torque A in the warning band (>= {} N m of {} N m)",
                value(s.warning_torque_a_nm, 1),
                value(s.limit_torque_a_nm, 1)
            ),
            caution(),
        );
    }
    if app.paused {
        return Line::styled("[=] PAUSED: R resumes, Space stops", caution());
    }
    Line::raw("")
}

fn draw_tabs(frame: &mut Frame, area: Rect, app: &App) {
    let mut spans = Vec::new();
    for (i, s) in Screen::TABS.iter().enumerate() {
        let label = format!("F{} {}", i + 2, s.title());
        if s.title() == app.screen.title() {
            spans.push(Span::styled(
                format!("[{label}]"),
                bold().add_modifier(Modifier::REVERSED),
            ));
        } else {
            spans.push(Span::raw(format!(" {label} ")));
        }
    }
    // The stop hint is laid out first, at the right: a narrow terminal cuts the tabs, never it.
    let stop = "SPACE/ESC=STOP";
    let [tabs, hint] =
        Layout::horizontal([Constraint::Min(0), Constraint::Length(stop.len() as u16)]).areas(area);
    spans.push(Span::raw(" F1 help"));
    frame.render_widget(Paragraph::new(Line::from(spans)), tabs);
    frame.render_widget(Paragraph::new(Span::styled(stop, bold())), hint);
}

/// Most rows the footer's message wraps to: a refusal with its remedy is read whole, never cut at
/// the terminal's edge, and the screen above keeps its room.
const FOOTER_MESSAGE_MAX_ROWS: u16 = 3;

/// The footer's message as shown (an error marked `[!]`).
fn footer_message(app: &App) -> Option<(String, bool)> {
    app.message().map(|m| {
        if m.error {
            (format!("[!] {}", m.text), true)
        } else {
            (m.text.clone(), false)
        }
    })
}

/// Rows the message takes wrapped at `width` columns (at least one, at most
/// [`FOOTER_MESSAGE_MAX_ROWS`]).
fn footer_message_rows(app: &App, width: u16) -> u16 {
    let Some((text, _)) = footer_message(app) else {
        return 1;
    };
    let para = Paragraph::new(text).wrap(Wrap { trim: false });
    (para.line_count(width.max(1)) as u16).clamp(1, FOOTER_MESSAGE_MAX_ROWS)
}

fn draw_footer(frame: &mut Frame, area: Rect, app: &App) {
    let [msg_area, keys_area] =
        Layout::vertical([Constraint::Min(1), Constraint::Length(1)]).areas(area);
    let msg = match footer_message(app) {
        Some((text, true)) => Paragraph::new(Line::styled(text, bold())),
        Some((text, false)) => Paragraph::new(Line::raw(text)),
        None => Paragraph::new(""),
    };
    frame.render_widget(msg.wrap(Wrap { trim: false }), msg_area);
    let keys = if app.help {
        "help: F1/?/Enter closes | Space/Esc STOP".to_string()
    } else if app.subject.editing_id {
        "typing subject id: Enter/Tab done | Backspace | Space/Esc STOP".to_string()
    } else if app.form.is_editing()
        || app.limits.is_editing()
        || app.subject.typing_length_b.is_some()
        || app.subject.typing_note.is_some()
    {
        if app.subject.typing_note.is_some() {
            "typing a note: Tab a space | Enter send | F2-F6 drop | Space/Esc STOP".to_string()
        } else {
            "typing: Enter take | Tab drop | Backspace | Space/Esc STOP".to_string()
        }
    } else {
        let mut k = match app.screen {
            Screen::Live if app.hands_available() => format!(
                "Lt/Rt hands | O off | C {} | ",
                if app.rehearsal.contracting {
                    "relax"
                } else {
                    "contract"
                }
            ),
            Screen::Live => String::new(),
            Screen::Setup => {
                "Enter id | N neutral | B/E ROM | I idle | T note | L limits | ".into()
            }
            Screen::Limits => "Up/Dn field | Enter edit | Y set | D reload | N back | ".into(),
            Screen::Subject => "Up/Dn field | Enter edit | Y save | N back | ".into(),
            Screen::Protocol => "Up/Dn field | Lt/Rt protocol | Enter edit | D defaults | ".into(),
            Screen::Confirm => "Y start | N back | ".into(),
            Screen::Trials => "Up/Dn | L reload | ".into(),
            Screen::Log => "Up/Dn/PgUp/PgDn scroll | ".into(),
        };
        if app.screen == Screen::Live {
            k.push_str(if app.chart_full {
                "M back | "
            } else {
                "M chart | "
            });
        }
        if app.can_acknowledge() {
            k.push_str("A ACKNOWLEDGE | ");
        }
        if app.protocol_running() {
            k.push_str("P pause | R resume | ");
        } else if !matches!(app.screen, Screen::Confirm | Screen::Limits) {
            k.push_str("S start | ");
        }
        k.push_str("Q quit");
        k
    };
    frame.render_widget(Paragraph::new(Line::styled(keys, dim())), keys_area);
}

/// `[####|.....]` for |v| of `limit`, the warning level marked `|`.
fn bar(v: f64, limit: f64, warning: f64, width: usize) -> String {
    if !v.is_finite() {
        return format!("[{:^width$}]", "stale");
    }
    if !(limit.is_finite() && limit > 0.0) {
        return format!("[{:^width$}]", "no limit");
    }
    let f = (v.abs() / limit).clamp(0.0, 1.0);
    let filled = (f * width as f64).round() as usize;
    let warn_at = if warning.is_finite() && warning > 0.0 {
        Some(((warning / limit).clamp(0.0, 1.0) * width as f64).round() as usize)
    } else {
        None
    };
    let mut s = String::from("[");
    for i in 0..width {
        s.push(if i < filled {
            '#'
        } else if Some(i) == warn_at {
            '|'
        } else {
            '.'
        });
    }
    s.push(']');
    s
}

/// `[....o.....]` for `v` in `[lo, hi]`, `<` / `>` beyond.
fn position(v: f64, lo: f64, hi: f64, width: usize) -> String {
    if !v.is_finite() {
        return format!("[{:^width$}]", "stale");
    }
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return format!("[{:^width$}]", "no range");
    }
    let mut cells = vec!['.'; width];
    let f = (v - lo) / (hi - lo);
    if f < 0.0 {
        cells[0] = '<';
    } else if f > 1.0 {
        cells[width - 1] = '>';
    } else {
        let i = (f * (width - 1) as f64).round() as usize;
        cells[i.min(width - 1)] = 'o';
    }
    format!("[{}]", cells.into_iter().collect::<String>())
}

fn value_lines(app: &App, s: Option<&LiveState>, stale: bool) -> Vec<Line<'static>> {
    let d = LiveState::default();
    let s = s.unwrap_or(&d);
    let v = |x: f64| if stale { f64::NAN } else { x };
    let w = 10;
    let mut lines = Vec::new();
    let torque = |name: &str, x: f64, limit: f64, warning: f64| {
        let over = x.is_finite() && limit.is_finite() && x.abs() > limit;
        let warn = x.is_finite() && warning.is_finite() && x.abs() >= warning;
        let mark = if over {
            "[!]"
        } else if warn {
            "[~]"
        } else if !x.is_finite() {
            "[?]"
        } else {
            ""
        };
        Line::raw(format!(
            "{name:<6}{:>8} N m {} {} {mark}",
            value(x, 1),
            bar(x, limit, warning, w),
            axis_label(limit)
        ))
    };
    lines.push(torque(
        "M_A",
        v(s.torque_a_nm),
        s.limit_torque_a_nm,
        s.warning_torque_a_nm,
    ));
    lines.push(torque(
        "M_B",
        v(s.torque_b_nm),
        s.limit_torque_b_nm,
        f64::NAN,
    ));
    let angle_a = v(s.angle_a_deg);
    let rom = app.subject.rom_done;
    lines.push(Line::raw(match rom {
        Some((lo, hi)) => format!(
            "{:<6}{:>8} deg {} ROM{}",
            "phi_A",
            value(angle_a, 1),
            position(angle_a, lo, hi, w),
            if angle_a.is_finite() && (angle_a < lo || angle_a > hi) {
                " [!]"
            } else if angle_a.is_finite() {
                ""
            } else {
                " [?]"
            }
        ),
        None => format!(
            "{:<6}{:>8} deg [ ROM not captured ]{}",
            "phi_A",
            value(angle_a, 1),
            if angle_a.is_finite() { "" } else { " [?]" }
        ),
    }));
    for (name, x) in [("phi_B", v(s.angle_b_deg)), ("phi_S", v(s.angle_s_deg))] {
        lines.push(Line::raw(format!(
            "{name:<6}{:>8} deg (no limit published){}",
            value(x, 1),
            if x.is_finite() { "" } else { " [?]" }
        )));
    }
    let lumbar = v(s.lumbar_deg);
    lines.push(Line::raw(if lumbar.is_finite() {
        format!("{:<6}{:>8} deg", "lumbar", value(lumbar, 1))
    } else if stale {
        format!("{:<6}{:>8} deg [?]", "lumbar", "stale")
    } else {
        format!("{:<6}{:>8} (no instrument gives it)", "lumbar", "--")
    }));
    lines
}

fn protocol_lines(app: &App, s: Option<&LiveState>) -> Vec<Line<'static>> {
    let Some(s) = s else {
        return vec![Line::raw("protocol: unknown (no live data)")];
    };
    let state = if s.protocol_running != 1 {
        "not running"
    } else if app.paused {
        "PAUSED"
    } else {
        "RUNNING"
    };
    let remaining = if s.remaining_s.is_finite() {
        format!("{:.1} s", s.remaining_s)
    } else {
        "until stopped".into()
    };
    let mut lines = vec![
        Line::from(vec![
            Span::raw("protocol "),
            Span::styled(or_dash(s.protocol.as_str()).to_string(), bold()),
            Span::raw(format!(" {state}")),
        ]),
        Line::raw(format!(
            "phase {}  cycle {} of {}",
            phase::name(s.phase),
            s.repetition,
            s.repetitions_total
        )),
        Line::raw(format!(
            "elapsed {}  remaining {remaining}",
            if s.elapsed_s.is_finite() {
                format!("{:.1} s", s.elapsed_s)
            } else {
                "?".into()
            }
        )),
        Line::raw(command_text(s)),
    ];
    if s.protocol_running != 1 && s.trials_ended > 0 {
        let style = if s.last_completed == 1 {
            bold()
        } else {
            caution()
        };
        let outcome = format!("last trial: {}", s.last_outcome.as_str());
        for piece in pieces(&outcome, LIVE_TEXT_WIDTH) {
            lines.push(Line::styled(piece, style));
        }
        // The folder's name on its own line: it fits the panel whole (subject, protocol, time).
        let folder = format!("  {}", s.last_trial.as_str());
        for piece in pieces(&folder, LIVE_TEXT_WIDTH) {
            lines.push(Line::raw(piece));
        }
    }
    lines
}

/// Text columns inside the Live values panel (its width less the border).
const LIVE_TEXT_WIDTH: usize = LIVE_PANEL_WIDTH as usize - 2;
/// The Live values panel's width.
const LIVE_PANEL_WIDTH: u16 = 42;

/// `text` cut into lines of at most `width` characters (a long word is cut, not lost).
fn pieces(text: &str, width: usize) -> Vec<String> {
    let chars: Vec<char> = text.chars().collect();
    chars
        .chunks(width.max(1))
        .map(|c| c.iter().collect())
        .collect()
}

fn draw_live(frame: &mut Frame, area: Rect, app: &App) {
    let [left, right] =
        Layout::horizontal([Constraint::Length(LIVE_PANEL_WIDTH), Constraint::Min(20)]).areas(area);
    let stale = app.state_stale();
    let s = app.latest();
    let mut lines = value_lines(app, s, stale);
    lines.push(Line::raw(""));
    lines.extend(protocol_lines(app, s));
    frame.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(if stale {
            "Live values [?] STALE"
        } else {
            "Live values"
        })),
        left,
    );
    let [top, bottom] =
        Layout::vertical([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(right);
    let now = app.history().points().last().map_or(0.0, |p| p.t_s);
    let over_time: Vec<(f64, f64)> = app
        .history()
        .torque_over_time(TORQUE_TIME_WINDOW_S)
        .into_iter()
        .map(|(t, m)| (t - now, m))
        .collect();
    let limit = s.map_or(f64::NAN, |s| s.limit_torque_a_nm);
    frame.render_widget(
        Plot {
            title: "M_A [N m] over t [s]".into(),
            series: vec![Series {
                points: &over_time,
                symbol: '*',
                style: Style::new(),
            }],
            x_range: Some((-TORQUE_TIME_WINDOW_S, 0.0)),
            x_labels: Some((format!("-{TORQUE_TIME_WINDOW_S:.0}s"), "now".into())),
            y_min_span: if limit.is_finite() {
                Some((-5.0, 5.0))
            } else {
                None
            },
            empty_text: "no torque data",
            ticks: false,
            marker: None,
        },
        top,
    );
    draw_characteristic(frame, bottom, app, false);
}

/// The live torque-angle characteristic (like the paper's fig. 4): this cycle's flexion and
/// extension in two colours and symbols, earlier cycles dim; `full`: the whole Live area (M),
/// with axis ticks and the current point marked.
fn draw_characteristic(frame: &mut Frame, area: Rect, app: &App, full: bool) {
    let b = app.history().branches();
    let angle = if b.lumbar { "lumbar" } else { "phi_A" };
    let now = app
        .history()
        .points()
        .last()
        .filter(|p| p.lumbar == b.lumbar)
        .map(|p| (p.angle_deg, p.torque_a_nm, '@', bold()));
    frame.render_widget(
        Plot {
            title: if full {
                format!("M_A [N m] over {angle} [deg]: + flexion  o extension  . earlier  @ now")
            } else {
                format!("M_A/{angle} [deg] +flex o ext .old")
            },
            series: vec![
                Series {
                    points: &b.earlier,
                    symbol: '.',
                    style: dim(),
                },
                Series {
                    points: &b.extension,
                    symbol: 'o',
                    style: Style::new().fg(Color::Cyan),
                },
                Series {
                    points: &b.flexion,
                    symbol: '+',
                    style: Style::new().fg(Color::Magenta),
                },
            ],
            x_range: None,
            x_labels: None,
            y_min_span: None,
            empty_text: "no torque-angle data",
            ticks: full,
            marker: if full { now } else { None },
        },
        area,
    );
}

/// What drive A follows: its torque or its position target, or none (quick stop, disabled).
fn command_text(s: &LiveState) -> String {
    let mut parts = Vec::new();
    if s.command_torque_a_nm.is_finite() {
        parts.push(format!("M_A {:.1} N m", s.command_torque_a_nm));
    }
    if s.command_angle_a_deg.is_finite() {
        parts.push(format!("phi_A {:.1} deg", s.command_angle_a_deg));
    }
    if parts.is_empty() {
        "command A: none (stopped or off)".to_string()
    } else {
        format!("command {}", parts.join("  "))
    }
}

fn check(done: bool) -> &'static str {
    if done { "[x]" } else { "[ ]" }
}

fn draw_setup(frame: &mut Frame, area: Rect, app: &App) {
    let sub = &app.subject;
    let s = app.latest();
    let idle = s.is_some_and(|s| s.phase == phase::IDLE || s.protocol_running == 0);
    let angle = s.map_or(f64::NAN, |s| s.angle_a_deg);
    let angle = if app.state_stale() { f64::NAN } else { angle };
    let id_text = if sub.editing_id {
        format!("[{}_]", sub.id)
    } else if sub.id.is_empty() {
        "(none: press Enter to type it)".to_string()
    } else {
        sub.id.clone()
    };
    let mut lines = vec![
        Line::from(vec![
            Span::raw("Subject id: "),
            Span::styled(id_text, bold()),
            Span::styled(
                if sub.id.is_empty() || sub.editing_id {
                    ""
                } else {
                    "   (U: sex, age, height, mass, group in subjects.csv)"
                },
                dim(),
            ),
        ]),
        Line::raw(""),
        Line::raw("Idle mode: no force on A; the investigator moves the table by hand."),
    ];
    if app.hands_available() {
        lines.push(Line::styled(
            "REHEARSAL: Lt/Rt your hands extend/flex the table 2 deg, O hands off,",
            caution(),
        ));
        lines.push(Line::styled(
            format!(
                "C subject contracts/relaxes. Now: {}",
                app.rehearsal.status()
            ),
            caution(),
        ));
    }
    lines.extend([
        Line::raw(match s {
            None => "machine: unknown (no live data)".to_string(),
            Some(s) => format!(
                "machine: phase {}, protocol {} {}{}",
                phase::name(s.phase),
                or_dash(s.protocol.as_str()),
                if s.protocol_running == 1 {
                    "running"
                } else {
                    "not running"
                },
                if idle { "" } else { " [!] not idle" }
            ),
        }),
        Line::raw(""),
        Line::raw(format!(
            "{} 1. Subject id typed (Enter)",
            check(!sub.id.is_empty())
        )),
        Line::raw(format!(
            "{} 2. Neutral: move the table to the neutral posture, press N",
            check(sub.neutral_deg.is_some())
        )),
        Line::raw(format!(
            "       phi_A now {} deg, neutral {}",
            value(angle, 1),
            sub.neutral_deg
                .map_or("not marked".to_string(), |n| format!("{n:.1} deg"))
        )),
        Line::raw(format!(
            "{} 3. ROM: press B, move to full flexion and extension, press E",
            check(sub.rom_done.is_some())
        )),
    ]);
    let rom = match (sub.rom_running, sub.rom_done, sub.rom.extremes_deg()) {
        (true, _, Some((lo, hi))) => format!("       RECORDING: seen {lo:.1} .. {hi:.1} deg"),
        (true, _, None) => "       RECORDING: no angle seen yet".to_string(),
        (false, Some((lo, hi)), _) => format!("       ROM {lo:.1} .. {hi:.1} deg"),
        (false, None, _) => "       not captured".to_string(),
    };
    lines.push(Line::raw(rom));
    // B's target as the controller holds it (its live state), or as it is being typed.
    let target_b = s.map_or(f64::NAN, |s| s.subject_length_b_deg);
    let b_text = match &sub.typing_length_b {
        Some(t) => format!("[{t}_] deg, Enter sends"),
        None if target_b.is_finite() => format!("{target_b:.1} deg"),
        None => "not set".to_string(),
    };
    lines.push(Line::raw(format!(
        "{} 4. B's target (subject length, G): {b_text}, B now {} deg",
        check(target_b.is_finite()),
        value(s.map_or(f64::NAN, |s| s.angle_b_deg), 1)
    )));
    lines.push(Line::raw(
        "[ ] 5. Choose the protocol (F4), check limits (L) and start (S)",
    ));
    // The note for the next trial as the controller holds it, or as it is being typed.
    let note = s.map_or("", |s| s.next_note.as_str());
    lines.push(Line::raw(match &sub.typing_note {
        Some(t) => format!("       note (T): [{t}_] Enter sends"),
        None if note.is_empty() => "       note for the next trial (T): none".to_string(),
        None => format!("       note for the next trial (T): {note}"),
    }));
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::bordered().title("Subject set-up (idle mode)")),
        area,
    );
}

fn draw_protocol(frame: &mut Frame, area: Rect, app: &App) {
    let form = &app.form;
    let mut choices = Vec::new();
    for (i, name) in form.choice_names().into_iter().enumerate() {
        if i == form.choice() {
            choices.push(Span::styled(
                format!("<{name}>"),
                bold().add_modifier(Modifier::REVERSED),
            ));
        } else {
            choices.push(Span::raw(format!(" {name} ")));
        }
    }
    let mut lines = vec![Line::from(choices), Line::raw("")];
    let key_w = form
        .fields()
        .iter()
        .map(|f| f.key.len())
        .max()
        .unwrap_or(0)
        .max(8);
    for (i, f) in form.fields().iter().enumerate() {
        let sel = i == form.selected();
        let marker = if sel { ">" } else { " " };
        let (text, style) = field_text(form.edit(), sel, &f.value, "(absent)");
        let hint = f.hint.map(|h| format!("  ({h})")).unwrap_or_default();
        lines.push(Line::from(vec![
            Span::raw(format!("{marker} {:<key_w$}  ", f.key)),
            Span::styled(text, style),
            Span::styled(hint, dim()),
        ]));
    }
    if form.fields().is_empty() {
        lines.push(Line::raw("  (no parameters)"));
    }
    lines.push(Line::raw(""));
    if let Some(why) = form.edit().and_then(|e| e.refusal.as_ref()) {
        lines.push(Line::styled(format!("[!] REFUSED: {why}"), bold()));
    } else if form.edit().is_some() {
        lines.push(Line::raw("value ok: Enter takes it"));
    } else {
        lines.push(Line::styled(
            "pre-filled with the paper's defaults; every value checked as typed",
            dim(),
        ));
    }
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::bordered().title("Protocol and parameters")),
        area,
    );
}

/// A form field's value as shown: what is being typed (with its verdict) in the selected field,
/// else the value, `empty` when it has none.
fn field_text(edit: Option<&Edit>, selected: bool, value: &str, empty: &str) -> (String, Style) {
    match edit {
        Some(e) if selected => {
            let verdict = if e.refusal.is_some() {
                " [!] refused"
            } else {
                " ok"
            };
            (format!("[{}_]{verdict}", e.buffer), bold())
        }
        _ => (
            if value.is_empty() { empty } else { value }.to_string(),
            if selected { bold() } else { Style::new() },
        ),
    }
}

fn draw_limits(frame: &mut Frame, area: Rect, app: &App) {
    let form = &app.limits;
    let mut lines = Vec::new();
    for (i, f) in form.fields().iter().enumerate() {
        let sel = i == form.selected();
        let marker = if sel { ">" } else { " " };
        let (text, style) = field_text(form.edit(), sel, &f.value, "?");
        lines.push(Line::from(vec![
            Span::raw(format!("{marker} {:<15}", f.label)),
            Span::styled(format!("{text:<10}"), style),
            Span::raw(format!(" {:<9}", f.unit)),
            Span::styled(f.key, dim()),
        ]));
    }
    lines.push(Line::raw(""));
    if let Some(why) = form.edit().and_then(|e| e.refusal.as_ref()) {
        lines.push(Line::styled(format!("[!] REFUSED: {why}"), bold()));
    } else if app.protocol_running() {
        lines.push(Line::styled(
            "[!] a protocol runs: limits are fixed until it ends",
            bold(),
        ));
    } else {
        lines.push(Line::raw(format!(
            "hard max torque A {TORQUE_A_HARD_MAX_NM:.0} N m; other limits and the ROM stay as they are"
        )));
    }
    lines.push(Line::styled("Y = SET LIMITS    N = back", bold()));
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::bordered().title("Limits (set only while no protocol runs)")),
        area,
    );
}

fn draw_subject(frame: &mut Frame, area: Rect, app: &App) {
    use super::subject_form::RowState;
    let Some(form) = app.subject_form() else {
        return;
    };
    let mut lines = vec![Line::from(vec![
        Span::raw("  subject id     "),
        Span::styled(form.id().to_string(), bold()),
    ])];
    for (i, (f, value)) in form.fields().enumerate() {
        let sel = i == form.selected();
        let marker = if sel { ">" } else { " " };
        let (text, style) = field_text(form.edit(), sel, value, "");
        lines.push(Line::from(vec![
            Span::raw(format!("{marker} {:<15}", f.label)),
            Span::styled(format!("{text:<24}"), style),
            Span::styled(format!(" {}", f.hint), dim()),
        ]));
    }
    lines.push(Line::raw(""));
    let path = app.trials_dir().join(SUBJECTS_FILE);
    if let Some(why) = form.edit().and_then(|e| e.refusal.as_ref()) {
        lines.push(Line::styled(format!("[!] REFUSED: {why}"), bold()));
    } else {
        lines.push(Line::raw(match form.state() {
            RowState::Reading => format!("reading {}", path.display()),
            RowState::New => format!("a new row in {}", path.display()),
            RowState::Found => format!("the row in {}", path.display()),
            RowState::Unreadable(why) => format!("[!] {why}"),
        }));
    }
    lines.push(Line::styled("Y = SAVE ROW    N = back", bold()));
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::bordered().title("Subject (subjects.csv beside the trials)")),
        area,
    );
}

fn draw_confirm(frame: &mut Frame, area: Rect, app: &App) {
    let form = &app.form;
    let s = app.latest();
    let mut lines = vec![Line::from(vec![
        Span::raw("Start "),
        Span::styled(form.spec().name(), bold()),
        Span::raw(" for subject "),
        Span::styled(or_dash(&app.subject.id).to_string(), bold()),
        Span::raw("?"),
    ])];
    let params: Vec<String> = form
        .fields()
        .iter()
        .filter(|f| !f.value.is_empty())
        .map(|f| format!("{} {}", f.key, f.value))
        .collect();
    lines.push(Line::raw(format!("parameters: {}", params.join(", "))));
    lines.push(Line::styled(
        "Limits (the controller's; fixed while the protocol runs):",
        bold(),
    ));
    match s {
        Some(s) if !app.state_stale() => {
            let pct = if s.limit_torque_a_nm.is_finite() && s.limit_torque_a_nm > 0.0 {
                format!(
                    "{:.0} %",
                    100.0 * s.warning_torque_a_nm / s.limit_torque_a_nm
                )
            } else {
                "?".into()
            };
            let over = s.limit_torque_a_nm > TORQUE_A_HARD_MAX_NM;
            lines.push(Line::raw(format!(
                "  torque A limit {} N m{} (hard max {TORQUE_A_HARD_MAX_NM:.0}), warning {} N m ({pct})",
                value(s.limit_torque_a_nm, 1),
                if over { " [!]" } else { "" },
                value(s.warning_torque_a_nm, 1)
            )));
            lines.push(Line::raw(format!(
                "  torque B limit {} N m",
                value(s.limit_torque_b_nm, 1)
            )));
        }
        _ => lines.push(Line::styled(
            "  [?] limits unknown: no live data from the controller",
            caution(),
        )),
    }
    // The controller's B target (not B's angle now: a length set-up checked against where B
    // stands would pass whatever the subject's length).
    let setup = app
        .subject
        .setup(s.map_or(f64::NAN, |s| s.subject_length_b_deg));
    let neutral = setup
        .neutral_angle_a_deg
        .map_or("not marked".to_string(), |n| format!("{n:.1} deg"));
    let rom = match app.subject.rom_done {
        Some((lo, hi)) => format!("{lo:.1} .. {hi:.1} deg"),
        None => "not captured".into(),
    };
    lines.push(Line::raw(format!(
        "set-up seen here: neutral {neutral}, ROM {rom}"
    )));
    if let Some(target) = form.spec().target_angle_a_deg(&setup) {
        let of = match form.spec() {
            ProtocolSpec::CyclicFlexion(p) => {
                format!(" ({:.0} % of the ROM from neutral)", p.amplitude_pct)
            }
            _ => String::new(),
        };
        lines.push(Line::styled(
            format!("target angle A {target:.1} deg{of}"),
            bold(),
        ));
    }
    match form
        .spec()
        .build(&setup)
        .map_err(|e| e.to_string())
        .and_then(|_| form.check_demands().map_err(|e| e.to_string()))
    {
        Ok(_) => lines.push(Line::raw("check against that set-up and the limits: ok")),
        Err(e) => lines.push(Line::styled(
            format!("[!] check against that set-up and the limits: {e}"),
            bold(),
        )),
    }
    if app.tripped() {
        lines.push(Line::styled(
            "[!] TRIPPED: acknowledge (A) before starting",
            alarm(),
        ));
    }
    lines.push(Line::raw(""));
    lines.push(Line::styled("Y = START    N = back", bold()));
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::bordered().title("Confirm start")),
        area,
    );
}

fn draw_trials(frame: &mut Frame, area: Rect, app: &App) {
    let t = &app.trials;
    let [left, right] =
        Layout::horizontal([Constraint::Length(39), Constraint::Min(20)]).areas(area);
    let mut items = Vec::new();
    if t.loading {
        items.push(Line::raw("reading..."));
    }
    if let Some(e) = &t.error {
        items.push(Line::styled("[!] cannot list", bold()));
        items.push(Line::raw(e.clone()));
    } else if t.entries.is_empty() && !t.loading {
        items.push(Line::raw("no trial folders"));
    }
    // Only the newest trial without an outcome can be the one a controller runs now.
    let protocol_running = app.latest().is_some_and(|s| s.protocol_running == 1);
    let running_index = t
        .entries
        .iter()
        .position(|e| e.info.outcome == analysis::trial::TrialOutcome::NoOutcomeYet)
        .filter(|_| protocol_running);
    for (i, e) in t.entries.iter().enumerate() {
        // `!`: the folder cannot be analysed (the summary says why).
        let mark = if e.summary.is_ok() { " " } else { "!" };
        let sel = if i == t.selected { ">" } else { " " };
        let style = if i == t.selected {
            bold()
        } else {
            Style::new()
        };
        let outcome = e.outcome_short(running_index == Some(i));
        items.push(Line::styled(
            format!("{sel}{mark}{:<30.30} {outcome}", e.label()),
            style,
        ));
    }
    frame.render_widget(
        Paragraph::new(items).block(Block::bordered().title(trials_title(&t.dir, left.width))),
        left,
    );
    let mut lines = Vec::new();
    match t.entries.get(t.selected) {
        None => lines.push(Line::raw("no trial selected")),
        Some(e) => {
            // The folder's name (the directory is the list's title).
            let folder = e.path.file_name().map_or_else(
                || e.path.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            );
            lines.push(Line::styled(folder, bold()));
            lines.push(Line::raw(format!(
                "outcome: {}",
                e.outcome_word(running_index == Some(t.selected))
            )));
            if !e.info.note.is_empty() {
                lines.push(Line::raw(format!("note: {}", e.info.note)));
            }
            match &e.summary {
                Err(why) => {
                    lines.push(Line::styled("[!] cannot be analysed:", bold()));
                    lines.push(Line::raw(why.to_string()));
                }
                Ok(sum) => {
                    let c = sum.counts;
                    lines.push(Line::raw(format!(
                        "{} rows; accepted flex {}/{}, ext {}/{}",
                        sum.rows, c.flexion_accepted, c.flexion, c.extension_accepted, c.extension
                    )));
                    if !sum.not_accepted.is_empty() {
                        lines.push(Line::raw(format!(
                            "not accepted: {}",
                            sum.not_accepted_words()
                        )));
                    }
                    let mut notes = Vec::new();
                    if sum.torn_last_line {
                        notes.push("torn last line dropped".to_string());
                    }
                    if sum.issues > 0 {
                        notes.push(format!("{} values missing", sum.issues));
                    }
                    if !notes.is_empty() {
                        lines.push(Line::raw(notes.join("; ")));
                    }
                    // The n behind each median is the accepted count above; a quantity that
                    // some accepted branches lack (a k_TP+15 beyond the data) says its own.
                    let fewer: Vec<String> = sum
                        .quantities
                        .iter()
                        .filter(|q| {
                            q.n_flexion != c.flexion_accepted
                                || q.n_extension != c.extension_accepted
                        })
                        .map(|q| {
                            format!(
                                "{} {}/{}",
                                analysis::report::quantity_name(q.quantity),
                                q.n_flexion,
                                q.n_extension
                            )
                        })
                        .collect();
                    if !fewer.is_empty() {
                        lines.push(Line::raw(format!("n only {}", fewer.join(", "))));
                    }
                    let angle = match sum.angle {
                        analysis::characteristic::AngleSource::Lumbar => "median, lumbar",
                        analysis::characteristic::AngleSource::MachineA => "median, phi_A",
                    };
                    lines.push(Line::styled(
                        format!("{angle:<17}{:>8}{:>8}{:>6}", "flexion", "extens.", "p"),
                        bold(),
                    ));
                    for q in &sum.quantities {
                        let med = |x: &Option<analysis::stats::quantiles::Quartiles>| {
                            x.as_ref()
                                .map_or("-".to_string(), |q| format!("{:.3}", q.median))
                        };
                        let p = q
                            .paired
                            .as_ref()
                            .map_or("-".to_string(), |r| format!("{:.3}", r.p_two_sided));
                        lines.push(Line::raw(format!(
                            "{:<17}{:>8}{:>8}{:>6}",
                            quantity_label(q.quantity),
                            med(&q.flexion),
                            med(&q.extension),
                            p
                        )));
                    }
                }
            }
        }
    }
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::bordered().title("Analysis summary")),
        right,
    );
}

/// `Trials in <dir>`, the directory's start cut (`...`) to fit a pane `width` wide: its end
/// names it.
fn trials_title(dir: &std::path::Path, width: u16) -> String {
    let dir = dir.display().to_string();
    let room = usize::from(width.saturating_sub(2)).saturating_sub("Trials in ".len());
    let n = dir.chars().count();
    if n <= room {
        return format!("Trials in {dir}");
    }
    let tail: String = dir.chars().skip(n + 3 - room.min(n + 3)).collect();
    format!("Trials in ...{tail}")
}

fn draw_log(frame: &mut Frame, area: Rect, app: &App) {
    let rows = area.height.saturating_sub(2) as usize;
    let inner_width = area.width.saturating_sub(2).max(1);
    let all: Vec<_> = app.log().collect();
    let end = all.len().saturating_sub(app.log_scroll);
    // From the newest line shown upwards, as many as fit once a long line wraps.
    let mut lines: Vec<Line> = Vec::new();
    let mut used = 0;
    for e in all[..end].iter().rev() {
        let t = e.t_s.map_or("      -".to_string(), |t| format!("{t:>7.2}"));
        let line = Line::raw(format!("{t} s  {}", e.text));
        let n = Paragraph::new(line.clone())
            .wrap(Wrap { trim: false })
            .line_count(inner_width);
        if used + n > rows && !lines.is_empty() {
            break;
        }
        used += n;
        lines.push(line);
    }
    lines.reverse();
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::bordered().title(format!(
                "Event log ({} lines{})",
                all.len(),
                if app.log_scroll > 0 { ", scrolled" } else { "" }
            ))),
        area,
    );
}

/// The keys, as the help overlay lists them.
pub const HELP: &[(&str, &str)] = &[
    (
        "Space / Esc",
        "STOP: trips at once, torque removed (always)",
    ),
    ("A", "acknowledge a trip (only while tripped)"),
    ("S", "start: shows limits, Y confirms"),
    ("P / R", "pause / resume the running protocol"),
    ("F2..F6", "Live, Setup, Protocol, Trials, Log"),
    ("Tab / S-Tab", "next / previous screen"),
    ("Setup", "Enter id, N neutral, B/E ROM, I idle, L limits"),
    ("", "G B's target (length), T a note, U subject's row"),
    ("Live", "M the torque-angle chart full screen, and back"),
    (
        "Lt/Rt, O, C",
        "rehearsal: hands extend/flex, hands off; contract",
    ),
    ("Protocol", "Up/Dn field, Lt/Rt protocol, Enter edit"),
    ("typing", "Enter take, Tab drop, Backspace"),
    ("F1 / ? / h", "this help (F1, ?, Enter close)"),
    ("Q / Ctrl-C", "quit (stops a running protocol)"),
];

fn draw_help(frame: &mut Frame, body: Rect) {
    let w = body.width.min(66);
    let h = body.height.min(HELP.len() as u16 + 2);
    let area = Rect {
        x: body.x + (body.width - w) / 2,
        y: body.y + (body.height - h) / 2,
        width: w,
        height: h,
    };
    let lines: Vec<Line> = HELP
        .iter()
        .map(|(k, v)| Line::raw(format!("{k:<13} {v}")))
        .collect();
    frame.render_widget(Clear, area);
    frame.render_widget(
        Paragraph::new(lines).block(Block::bordered().title("Help (keys)")),
        area,
    );
}

fn or_dash(s: &str) -> &str {
    if s.is_empty() { "-" } else { s }
}
