//! Which machine a workflow opens, and the machine it opened: the twin in process (with
//! its controller for the job's machine, knife and block) or a controller on a serial
//! port. `machine` runs jobs on it, `link` holds it open between steps.

use driver::emulator::{Controller, ControllerConfig, Faults};
use driver::machine::Machine;
use driver::serial::{SerialConfig, SerialMachine};
use driver::twin::TwinMachine;
use scenes::machine::{Knife, MachineSettings};
use scenes::Block;
use serde::{Deserialize, Serialize};

/// Which machine a job runs on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// The machine twin, in process.
    Twin {
        /// Machine seconds per wall second (1 = real time; 0 = as fast as possible).
        speed: f64,
        /// Faults injected into the twin's controller.
        faults: Faults,
    },
    /// A GRBL/grblHAL controller on a serial port (or a `twin-serve` link).
    Port { port: String, baud: u32 },
}

/// The twin's controller for `machine`, cutting `block` with `knife`.
pub fn twin_controller(
    machine: &MachineSettings,
    knife: Knife,
    block: Option<Block>,
    faults: Faults,
) -> Controller {
    let mut cfg = ControllerConfig::new(machine, knife);
    cfg.block = block;
    Controller::new(cfg, faults)
}

/// A machine a workflow opened: the twin in process (kept, to read what it did) or a
/// controller on a serial port.
pub(crate) enum Opened {
    Twin(Box<TwinMachine>),
    Serial(Box<SerialMachine>),
}

impl Opened {
    /// The machine `target` names: the twin cutting `block` with `knife` (at its speed;
    /// 0 = as fast as possible), or the port; both with the watchdog `watchdog_s`.
    pub(crate) fn open(
        target: &Target,
        machine: &MachineSettings,
        knife: Knife,
        block: Option<Block>,
        watchdog_s: f64,
    ) -> Opened {
        match target {
            Target::Twin { speed, faults } => {
                let ctl = twin_controller(machine, knife, block, faults.clone());
                let mut t = TwinMachine::new(ctl);
                t.speed = if *speed > 0.0 { *speed } else { f64::INFINITY };
                t.watchdog_s = watchdog_s;
                Opened::Twin(Box::new(t))
            }
            Target::Port { port, baud } => {
                let mut cfg = SerialConfig::new(port);
                cfg.baud = *baud;
                cfg.watchdog_s = watchdog_s;
                Opened::Serial(Box::new(SerialMachine::new(cfg)))
            }
        }
    }

    pub(crate) fn machine(&mut self) -> &mut dyn Machine {
        match self {
            Opened::Twin(t) => t.as_mut(),
            Opened::Serial(s) => s.as_mut(),
        }
    }

    /// The twin's pace and watchdog from `target` (a held twin given a new pace).
    pub(crate) fn pace(&mut self, target: &Target, watchdog_s: f64) {
        if let (Opened::Twin(t), Target::Twin { speed, .. }) = (self, target) {
            t.speed = if *speed > 0.0 { *speed } else { f64::INFINITY };
            t.watchdog_s = watchdog_s;
        }
    }

    /// The twin no faster than real time.
    pub(crate) fn no_faster_than_real_time(&mut self) {
        if let Opened::Twin(t) = self {
            t.speed = t.speed.min(1.0);
        }
    }

    pub(crate) fn twin(&self) -> Option<&TwinMachine> {
        match self {
            Opened::Twin(t) => Some(t),
            Opened::Serial(_) => None,
        }
    }
}
