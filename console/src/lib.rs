//! # console — honeycut's operator console
//!
//! One window for the paper's workflow: Machine (twin or serial port), Load (a block map
//! generated or from a file, a pattern), Scan (the twin camera), Plan (the knife-angle
//! limit as a slider that replans, the problem points listed and clickable), Validate (the
//! Monte Carlo verdict and the cuts at risk), Simulate (the machine twin played back in
//! the view, walls severing, cuts coloured by their physics damage) and Start — enabled
//! only after a simulation and a passed validation of the plan on screen, or an override
//! with its reason — with Stop (knife up), cut k of n, the live position against the
//! twin's, and Resume from the journal.
//!
//! egui on eframe with its wgpu backend (winit). The console calls the application layer
//! (`workflows`) only, on a worker thread ([`worker`]); the window keeps drawing while it
//! runs. [`Console::ui`] draws everything: the window ([`run`]) and the tests
//! (`egui_kittest`) both call it.

mod app;
pub mod session;
pub mod view;
pub mod worker;

pub use app::{
    CameraChoice, Console, ConsoleApp, ConsoleOptions, Level, Playback, TargetChoice, FIRST_STEPS,
    SCAN_FRAMES,
};

/// Opens the console's window and runs it until it is closed.
pub fn run(options: ConsoleOptions) -> Result<(), String> {
    let native = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default()
            .with_title("honeycut console")
            .with_inner_size([1400.0, 900.0]),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "honeycut console",
        native,
        Box::new(move |_cc| Ok(Box::new(ConsoleApp(Console::new(options))))),
    )
    .map_err(|e| {
        format!(
            "cannot open the console's window: {e} (it needs a display: DISPLAY set to an X server, or run it under xvfb-run; and a Vulkan or OpenGL driver: apt install mesa-vulkan-drivers)"
        )
    })
}
