//! A fixed timeline of steps for the sequences that do not depend on what they
//! measure (flow coefficient, valve timing, pump leakage): each step holds its valve
//! commands and apparatus settings for its duration, may re-plumb the bench when it
//! begins, and may be a measurement window (phase events at its start and end).

use super::Output;
use crate::backend::{Apparatus, Configuration};
use model::Channel;
use recording as rec;
use serde_json::{Map, Value};

/// One step of a timeline.
#[derive(Debug, Clone)]
pub struct Step {
    /// Duration [s].
    pub duration: f64,
    /// Re-plumb the bench when the step begins.
    pub configure: Option<Configuration>,
    /// Valve commands during the step.
    pub commands: [bool; 11],
    /// Apparatus settings during the step.
    pub apparatus: Apparatus,
    /// Setpoint record during the step.
    pub setpoint: rec::Setpoint,
    /// Opens a measurement window when the step begins: phase name and `data`.
    pub opens: Option<(&'static str, Map<String, Value>)>,
    /// Closes the open window when the step ends.
    pub closes: bool,
}

impl Step {
    /// A step of `duration` with everything off.
    pub fn new(duration: f64) -> Step {
        Step {
            duration,
            configure: None,
            commands: [false; 11],
            apparatus: Apparatus::default(),
            setpoint: rec::Setpoint::default(),
            opens: None,
            closes: false,
        }
    }

    /// This step as a whole window.
    pub fn window(mut self, name: &'static str, data: Map<String, Value>) -> Step {
        self.opens = Some((name, data));
        self.closes = true;
        self
    }
}

/// Plays a list of steps tick by tick.
#[derive(Debug, Clone)]
pub struct Timeline {
    steps: Vec<Step>,
    current: usize,
    ends_at: f64,
    started: bool,
    open: Option<(&'static str, Map<String, Value>)>,
}

impl Timeline {
    /// A timeline starting at t = 0.
    pub fn new(steps: Vec<Step>) -> Timeline {
        Timeline { steps, current: 0, ends_at: 0.0, started: false, open: None }
    }

    /// Sum of the step durations [s].
    pub fn duration(&self) -> f64 {
        self.steps.iter().map(|s| s.duration).sum()
    }

    /// The configuration of the first step that sets one.
    pub fn first_configuration(&self) -> Option<Configuration> {
        self.steps.iter().find_map(|s| s.configure)
    }

    fn begin(&mut self, t: f64, out: &mut Output) {
        let s = &self.steps[self.current];
        self.ends_at = t + s.duration;
        if let Some(c) = s.configure {
            out.configure = Some(c);
        }
        if let Some((name, data)) = &s.opens {
            out.events.push(super::phase_start(t, name, data.clone()));
            self.open = Some((name, data.clone()));
        }
    }

    /// One tick at `t`: the active step's outputs, phase events at step boundaries.
    pub fn tick(&mut self, t: f64, out: &mut Output) {
        // Half a tick of tolerance so a step of n ms lasts exactly n ticks.
        const EPS: f64 = 0.5e-3;
        if !self.started {
            self.started = true;
            if self.steps.is_empty() {
                out.done = true;
                return;
            }
            self.begin(t, out);
        }
        while self.current < self.steps.len() && t + EPS >= self.ends_at {
            if self.steps[self.current].closes {
                if let Some((name, data)) = self.open.take() {
                    out.events.push(super::phase_end(t, name, data));
                }
            }
            self.current += 1;
            if self.current < self.steps.len() {
                self.begin(t, out);
            }
        }
        match self.steps.get(self.current) {
            Some(s) => {
                out.commands = s.commands;
                out.apparatus = s.apparatus;
                out.setpoint = s.setpoint;
            }
            None => {
                out.commands = [false; 11];
                out.done = true;
            }
        }
    }
}

/// A program that plays a fixed timeline (flow coefficient, valve timing, pump
/// leakage): the sequences differ only in the steps they build.
#[derive(Debug, Clone)]
pub struct TimelineProgram {
    timeline: Timeline,
    first: Configuration,
    required: &'static [Channel],
}

impl TimelineProgram {
    /// Plays `steps`; starts plumbed as the first step's configuration, else
    /// `fallback`; `required` channels must be in the run.
    pub fn new(steps: Vec<Step>, fallback: Configuration, required: &'static [Channel]) -> TimelineProgram {
        let timeline = Timeline::new(steps);
        let first = timeline.first_configuration().unwrap_or(fallback);
        TimelineProgram { timeline, first, required }
    }
}

impl super::Program for TimelineProgram {
    fn configuration(&self) -> Configuration {
        self.first
    }

    fn required_channels(&self) -> &'static [Channel] {
        self.required
    }

    fn bind(&mut self, channels: &[String]) -> Result<(), String> {
        self.required.iter().try_for_each(|c| super::channel(channels, *c).map(|_| ()))
    }

    fn planned_duration(&self) -> f64 {
        self.timeline.duration()
    }

    fn max_duration(&self) -> f64 {
        self.timeline.duration() + 0.01
    }

    fn tick(&mut self, t: f64, _values: &[f64], out: &mut Output) {
        self.timeline.tick(t, out);
    }
}
