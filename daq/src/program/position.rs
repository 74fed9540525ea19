//! Closed-loop position experiment: the model's controller on the reference profile,
//! the virtual load on the load cylinder (MODEL.md §4, §7).

use super::{HeldChannel, Output, Program};
use crate::backend::Configuration;
use model::controller::Controller;
use model::experiment::Profile;
use model::Channel;
use recording as rec;

/// The position experiment.
pub struct PositionProgram {
    reference: Profile,
    load: Profile,
    duration: f64,
    controller: Controller,
    x: HeldChannel,
    final_error: f64,
}

impl PositionProgram {
    /// Program for a reference, a load profile and a duration, with the controller
    /// built from the documented rig and the experiment's gains.
    pub fn new(reference: Profile, load: Profile, duration: f64, controller: Controller) -> PositionProgram {
        PositionProgram { reference, load, duration, controller, x: HeldChannel::UNBOUND, final_error: f64::NAN }
    }
}

impl Program for PositionProgram {
    fn configuration(&self) -> Configuration {
        Configuration::Deha
    }

    fn initial_position(&self) -> f64 {
        self.reference.initial
    }

    fn required_channels(&self) -> &'static [Channel] {
        &[Channel::Position]
    }

    fn bind(&mut self, channels: &[String]) -> Result<(), String> {
        self.x.bind(channels, Channel::Position)
    }

    fn planned_duration(&self) -> f64 {
        self.duration
    }

    fn tick(&mut self, t: f64, values: &[f64], out: &mut Output) {
        let x_ref = self.reference.value(t);
        let f_load = self.load.value(t);
        let x = self.x.read(values);
        let c = out.time_controller(|| self.controller.step(t, x_ref, x));
        self.final_error = x_ref - x;
        out.commands = c.commands;
        out.apparatus.load = f_load;
        out.setpoint = rec::Setpoint { x_ref: Some(x_ref), f_l_set: Some(f_load), ..Default::default() };
        out.controller = Some((&c).into());
    }

    fn final_error(&self) -> Option<f64> {
        Some(self.final_error)
    }
}
