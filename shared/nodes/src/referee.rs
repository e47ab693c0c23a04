//! Trials without ground truth: on a real field no physics referee exists, so this node is the
//! run's one writer of `world/trial_events`. It decides from the percepts (the interceptor
//! touching the ball, the ball reaching a receiver, the time-out) and takes operator requests
//! (`rivals trial start|passer|interceptor|draw|pause|resume`) on `referee/requests`, which
//! always override it; a request that does not fit the state (an end with no trial running) is
//! refused and counted. Its state goes out on `referee/state` at every frame it sees.
//!
//! The automatic rules are heuristics on the percepts (see [`RefereeRules`]), not the
//! simulator's geometry: where the cameras cannot see a decision, the operator makes it.

use rivals_contract::{Agent, Outcome, Percept, RefereeState, TrialAction, TrialEvent, TrialEventKind, TrialRequest, VIS_BALL_OMNI, VIS_RECEIVER_LEFT_OMNI, VIS_RECEIVER_RIGHT_OMNI, topics};
use rivals_node::{Delivered, Ended, Flow, Input, Io, Node, NodeError, Output, Ports, Settings};

/// The automatic rules.
#[derive(Debug, Clone, PartialEq)]
pub struct RefereeRules {
    /// Start the next trial by itself, this many frames after the last one ended (and the
    /// first on the first percept). `None`: the operator starts every trial.
    pub auto_start_gap: Option<u32>,
    /// A trial running this many frames ends as a draw.
    pub timeout_frames: u32,
    /// The interceptor's omni camera sees the ball this close (m): the interceptor touched it.
    pub touch_distance: f64,
    /// The passer's omni camera sees the ball at least this far (m) ...
    pub pass_distance: f64,
    /// ... within this bearing (rad) of a receiver it sees ...
    pub pass_bearing: f64,
    /// ... for this many frames in a row: the ball reached that receiver.
    pub pass_frames: u32,
    /// The omni camera's half-radius distance (m): percepts give distances as image fractions.
    pub omni_half_radius_distance: f64,
}

impl Default for RefereeRules {
    fn default() -> Self {
        RefereeRules { auto_start_gap: None, timeout_frames: 300, touch_distance: 0.2, pass_distance: 1.2, pass_bearing: 0.2, pass_frames: 3, omni_half_radius_distance: 0.8 }
    }
}

/// Why a request was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// An end (passer / interceptor / draw) with no trial running.
    #[error("no trial is running")]
    NoTrial,
    /// A start while a trial runs.
    #[error("trial {0} is running; end it first")]
    Running(u32),
    /// Pause while paused, resume while running.
    #[error("automatic decisions are already {0}")]
    Already(&'static str),
    /// The run is over.
    #[error("the run is over")]
    RunOver,
}

/// The referee's state machine (no IPC): percepts and requests in, trial events out.
#[derive(Debug, Clone)]
pub struct Referee {
    rules: RefereeRules,
    total: u32,
    trial: u32,
    running: bool,
    paused: bool,
    start_frame: u64,
    ended_at: Option<u64>,
    ended: u32,
    refused: u32,
    applied: u32,
    pass_streak: u32,
    run_over: bool,
}

/// A decided event and the frame it is stamped with.
pub type Stamped = (u64, TrialEvent);

impl Referee {
    /// A referee for a run of `total` trials (0: until stopped).
    pub fn new(rules: RefereeRules, total: u32) -> Referee {
        Referee { rules, total, trial: 0, running: false, paused: false, start_frame: 0, ended_at: None, ended: 0, refused: 0, applied: 0, pass_streak: 0, run_over: false }
    }

    /// The state as published.
    pub fn state(&self) -> RefereeState {
        RefereeState { running: self.running as u8, paused: self.paused as u8, reserved: 0, trial: self.trial, ended: self.ended, refused: self.refused, applied: self.applied }
    }

    /// True once the last trial ended.
    pub fn run_over(&self) -> bool {
        self.run_over
    }

    fn event(&self, kind: TrialEventKind, outcome: Outcome, frames: u32, receiver: u8) -> TrialEvent {
        TrialEvent { kind: kind.into(), outcome: outcome.into(), receiver, reserved: 0, trial: self.trial, frames, total_trials: self.total }
    }

    fn start(&mut self, frame: u64) -> Vec<Stamped> {
        self.trial += 1;
        self.running = true;
        self.start_frame = frame;
        self.pass_streak = 0;
        vec![(frame, self.event(TrialEventKind::Start, Outcome::None, 0, 255))]
    }

    fn end(&mut self, frame: u64, outcome: Outcome, receiver: u8) -> Vec<Stamped> {
        let frames = frame.saturating_sub(self.start_frame) as u32;
        self.running = false;
        self.ended += 1;
        self.ended_at = Some(frame);
        let mut out = vec![(frame, self.event(TrialEventKind::End, outcome, frames, receiver))];
        if self.total > 0 && self.ended >= self.total {
            self.run_over = true;
            out.push((frame, self.event(TrialEventKind::RunEnd, Outcome::None, 0, 255)));
        }
        out
    }

    /// An operator request, the newest frame seen being `frame`: events stamped `frame + 1`.
    pub fn request(&mut self, action: TrialAction, frame: u64) -> Result<Vec<Stamped>, Refusal> {
        let result = self.decide_request(action, frame + 1);
        match &result {
            Ok(_) => self.applied += 1,
            Err(_) => self.refused += 1,
        }
        result
    }

    fn decide_request(&mut self, action: TrialAction, at: u64) -> Result<Vec<Stamped>, Refusal> {
        if self.run_over {
            return Err(Refusal::RunOver);
        }
        match action {
            TrialAction::Start if self.running => Err(Refusal::Running(self.trial)),
            TrialAction::Start => Ok(self.start(at)),
            TrialAction::Passer | TrialAction::Interceptor | TrialAction::Draw if !self.running => Err(Refusal::NoTrial),
            TrialAction::Passer => Ok(self.end(at, Outcome::PasserSuccess, 255)),
            TrialAction::Interceptor => Ok(self.end(at, Outcome::InterceptorSuccess, 255)),
            TrialAction::Draw => Ok(self.end(at, Outcome::Draw, 255)),
            TrialAction::Pause if self.paused => Err(Refusal::Already("paused")),
            TrialAction::Resume if !self.paused => Err(Refusal::Already("running")),
            TrialAction::Pause | TrialAction::Resume => {
                self.paused = action == TrialAction::Pause;
                Ok(Vec::new())
            }
        }
    }

    fn distance(&self, rho: f32) -> f64 {
        let rho = (rho as f64).clamp(0.0, 0.999);
        self.rules.omni_half_radius_distance * rho / (1.0 - rho)
    }

    /// An agent's percept of `frame`: events stamped `frame + 1`.
    pub fn percept(&mut self, agent: Agent, frame: u64, p: &Percept) -> Vec<Stamped> {
        if self.run_over || self.paused {
            return Vec::new();
        }
        let at = frame + 1;
        if !self.running {
            return match self.rules.auto_start_gap {
                Some(gap) if self.ended_at.is_none_or(|e| at >= e + gap as u64) => self.start(at),
                _ => Vec::new(),
            };
        }
        if at >= self.start_frame + self.rules.timeout_frames as u64 {
            return self.end(at, Outcome::Draw, 255);
        }
        let f = &p.features;
        let ball = p.visible & VIS_BALL_OMNI != 0;
        match agent {
            Agent::Interceptor if ball && self.distance(f.ball_omni_dist) <= self.rules.touch_distance => self.end(at, Outcome::InterceptorSuccess, 255),
            Agent::Passer => {
                let near = |flag: u16, angle: f32| p.visible & flag != 0 && angle_between(f.ball_omni_angle, angle) <= self.rules.pass_bearing;
                let far = ball && self.distance(f.ball_omni_dist) >= self.rules.pass_distance;
                let receiver = if far && near(VIS_RECEIVER_LEFT_OMNI, f.receiver_left_omni_angle) {
                    Some(0)
                } else if far && near(VIS_RECEIVER_RIGHT_OMNI, f.receiver_right_omni_angle) {
                    Some(1)
                } else {
                    None
                };
                self.pass_streak = if receiver.is_some() { self.pass_streak + 1 } else { 0 };
                match receiver {
                    Some(r) if self.pass_streak >= self.rules.pass_frames => self.end(at, Outcome::PasserSuccess, r),
                    _ => Vec::new(),
                }
            }
            _ => Vec::new(),
        }
    }
}

fn angle_between(a: f32, b: f32) -> f64 {
    let d = (a as f64 - b as f64).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

/// The referee node.
pub struct RefereeNode {
    ports: Ports,
    percepts: [Input<Percept>; 2],
    requests: Input<TrialRequest>,
    events: Output<TrialEvent>,
    state_out: Output<RefereeState>,
    rules: RefereeRules,
    referee: Option<Referee>,
    frame: u64,
}

impl RefereeNode {
    /// A referee with `rules`; the number of trials comes from the run's settings.
    pub fn new(rules: RefereeRules) -> RefereeNode {
        let mut ports = Ports::new();
        let percepts = [ports.input(&topics::PERCEPT_PASSER), ports.input(&topics::PERCEPT_INTERCEPTOR)];
        let requests = ports.input(&topics::TRIAL_REQUESTS);
        let events = ports.output(&topics::TRIAL_EVENTS);
        let state_out = ports.output(&topics::REFEREE_STATE);
        RefereeNode { ports, percepts, requests, events, state_out, rules, referee: None, frame: 0 }
    }

    fn publish<I: Io>(&mut self, io: &mut I, events: Vec<Stamped>) -> Result<(), NodeError> {
        for (frame, e) in events {
            io.send(self.events, frame, None, e)?;
        }
        Ok(())
    }
}

impl Node for RefereeNode {
    fn name(&self) -> &str {
        "referee"
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    fn start(&mut self, settings: &Settings) -> Result<(), NodeError> {
        self.referee = Some(Referee::new(self.rules.clone(), settings.trials));
        Ok(())
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        while let Some(r) = io.recv(self.requests)? {
            let (action, pid) = (r.payload().action(), r.payload().sender_pid);
            drop(r);
            let Ok(action) = action else { continue };
            let frame = self.frame;
            let referee = self.referee.as_mut().ok_or_else(|| NodeError::logic("the referee was not started"))?;
            match referee.request(action, frame) {
                Ok(events) => {
                    tracing::info!("operator (pid {pid}): {}", action.name());
                    self.publish(io, events)?;
                }
                Err(why) => tracing::warn!("operator (pid {pid}): {} refused: {why}", action.name()),
            }
        }
        for (i, agent) in Agent::ALL.iter().enumerate() {
            while let Some(p) = io.recv(self.percepts[i])? {
                let (frame, percept) = (p.header().frame, *p.payload());
                drop(p);
                self.frame = self.frame.max(frame);
                let events = self.referee.as_mut().map(|r| r.percept(*agent, frame, &percept)).unwrap_or_default();
                self.publish(io, events)?;
            }
        }
        let referee = self.referee.as_ref().ok_or_else(|| NodeError::logic("the referee was not started"))?;
        let (state, over) = (referee.state(), referee.run_over());
        io.send(self.state_out, self.frame, None, state)?;
        Ok(if over { Flow::Finished } else { Flow::Continue })
    }

    fn stop<I: Io>(&mut self, _io: &mut I, _ended: Ended) -> Result<String, NodeError> {
        let s = self.referee.as_ref().map(|r| r.state()).unwrap_or(RefereeState { running: 0, paused: 0, reserved: 0, trial: 0, ended: 0, refused: 0, applied: 0 });
        Ok(format!("referee: {} trials ended, {} operator requests applied, {} refused", s.ended, s.applied, s.refused))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rivals_contract::{PerceptFeatures, VIS_RECEIVER_LEFT_OMNI};

    fn kinds(events: &[Stamped]) -> Vec<(u64, TrialEventKind, Outcome)> {
        events.iter().map(|(f, e)| (*f, e.kind().unwrap(), e.outcome().unwrap())).collect()
    }

    #[test]
    fn operator_requests_that_do_not_fit_the_state_are_refused() {
        let mut r = Referee::new(RefereeRules::default(), 2);
        assert_eq!(r.request(TrialAction::Draw, 5), Err(Refusal::NoTrial), "an end with no trial running");
        assert_eq!(kinds(&r.request(TrialAction::Start, 5).unwrap()), [(6, TrialEventKind::Start, Outcome::None)]);
        assert_eq!(r.request(TrialAction::Start, 7), Err(Refusal::Running(1)));
        assert_eq!(r.request(TrialAction::Resume, 7), Err(Refusal::Already("running")));
        assert_eq!(r.request(TrialAction::Pause, 7), Ok(vec![]));
        assert_eq!(r.request(TrialAction::Pause, 7), Err(Refusal::Already("paused")));
        let end = r.request(TrialAction::Passer, 20).unwrap();
        assert_eq!(kinds(&end), [(21, TrialEventKind::End, Outcome::PasserSuccess)]);
        assert_eq!(end[0].1.frames, 15);
        r.request(TrialAction::Start, 30).unwrap();
        assert_eq!(kinds(&r.request(TrialAction::Interceptor, 40).unwrap()), [(41, TrialEventKind::End, Outcome::InterceptorSuccess), (41, TrialEventKind::RunEnd, Outcome::None)]);
        assert_eq!(r.request(TrialAction::Start, 50), Err(Refusal::RunOver));
        let s = r.state();
        assert_eq!((s.ended, s.applied, s.refused, s.running), (2, 5, 5, 0));
    }

    fn percept(visible: u16, ball_dist_rho: f32, ball_angle: f32, left_angle: f32) -> Percept {
        Percept {
            visible,
            features: PerceptFeatures { ball_omni_dist: ball_dist_rho, ball_omni_angle: ball_angle, receiver_left_omni_angle: left_angle, ..bytemuck::Zeroable::zeroed() },
            ..Percept::default()
        }
    }

    #[test]
    fn the_automatic_rules_start_time_out_and_decide_from_percepts() {
        let rules = RefereeRules { auto_start_gap: Some(10), timeout_frames: 50, ..RefereeRules::default() };
        let mut r = Referee::new(rules, 0);
        let nothing = percept(0, 0.0, 0.0, 0.0);
        assert_eq!(kinds(&r.percept(Agent::Passer, 0, &nothing)), [(1, TrialEventKind::Start, Outcome::None)], "the first percept starts trial 1");
        assert!(r.percept(Agent::Passer, 49, &nothing).is_empty());
        assert_eq!(kinds(&r.percept(Agent::Passer, 50, &nothing)), [(51, TrialEventKind::End, Outcome::Draw)], "time-out after 50 frames");
        assert!(r.percept(Agent::Passer, 59, &nothing).is_empty(), "the gap");
        assert_eq!(kinds(&r.percept(Agent::Passer, 60, &nothing))[0].1, TrialEventKind::Start);
        // The interceptor sees the ball at rho 0.15 (0.14 m): touched.
        let touch = percept(VIS_BALL_OMNI, 0.15, 0.0, 0.0);
        assert!(r.percept(Agent::Passer, 62, &touch).is_empty(), "the passer near the ball decides nothing");
        assert_eq!(kinds(&r.percept(Agent::Interceptor, 62, &touch)), [(63, TrialEventKind::End, Outcome::InterceptorSuccess)]);
        // Ball far (rho 0.7: 1.87 m) on the left receiver's bearing for 3 frames: a pass.
        r.request(TrialAction::Start, 70).unwrap();
        let pass = percept(VIS_BALL_OMNI | VIS_RECEIVER_LEFT_OMNI, 0.7, 1.0, 1.1);
        assert!(r.percept(Agent::Passer, 80, &pass).is_empty());
        assert!(r.percept(Agent::Passer, 81, &pass).is_empty());
        let end = r.percept(Agent::Passer, 82, &pass);
        assert_eq!(kinds(&end), [(83, TrialEventKind::End, Outcome::PasserSuccess)]);
        assert_eq!(end[0].1.receiver, 0);
        // Paused: no automatic decisions, operator still decides.
        r.request(TrialAction::Start, 90).unwrap();
        r.request(TrialAction::Pause, 90).unwrap();
        assert!(r.percept(Agent::Interceptor, 91, &touch).is_empty());
        assert!(r.percept(Agent::Interceptor, 500, &nothing).is_empty(), "no time-out while paused");
        assert_eq!(kinds(&r.request(TrialAction::Draw, 501).unwrap())[0].2, Outcome::Draw);
    }
}
