//! The workflows' error: what went wrong, in words an operator can act on, with the
//! library error underneath as its source.

use std::path::{Path, PathBuf};

/// Every way a workflow fails.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The request cannot be carried out as given: the message says which value and
    /// what to give instead.
    #[error("{0}")]
    Request(String),
    /// A file could not be read or written.
    #[error("{}: {what}: {source}", path.display())]
    File {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// A file was read but is not what the workflow needs (the message says why).
    #[error("{}: {message}", path.display())]
    Content { path: PathBuf, message: String },
    /// The caller asked the workflow to stop.
    #[error("stopped on request{}", if what.is_empty() { String::new() } else { format!(" ({what})") })]
    Cancelled { what: String },
    #[error(transparent)]
    Block(#[from] scenes::BlockError),
    #[error(transparent)]
    Generate(#[from] scenes::generate::GenerateError),
    #[error(transparent)]
    Pattern(#[from] scenes::pattern::PatternError),
    #[error(transparent)]
    Settings(#[from] planner::settings::SettingsError),
    #[error(transparent)]
    Plan(#[from] planner::PlanError),
    #[error(transparent)]
    PlanFile(#[from] planner::plan::PlanFileError),
    #[error(transparent)]
    Gcode(#[from] planner::gcode::GcodeError),
    #[error(transparent)]
    Twin(#[from] twin::TwinError),
    #[error(transparent)]
    Compression(#[from] physics::compress::CompressionError),
    #[error(transparent)]
    Picture(#[from] render::RenderError),
    #[error(transparent)]
    Job(#[from] driver::job::JobError),
    #[error(transparent)]
    Journal(#[from] driver::journal::JournalError),
    #[error(transparent)]
    Run(#[from] driver::runner::RunError),
    #[error(transparent)]
    Machine(#[from] driver::MachineError),
    #[error(transparent)]
    Record(#[from] driver::record::RecordError),
    #[error(transparent)]
    Pty(#[from] driver::pty::PtyError),
    #[error(transparent)]
    Scan(#[from] vision::scan::ScanError),
    #[error(transparent)]
    Map(#[from] vision::map::MapError),
    #[error(transparent)]
    Camera(#[from] vision::camera::CameraError),
    #[error(transparent)]
    Panorama(#[from] vision::panorama::PanoramaError),
    #[error(transparent)]
    Frames(#[from] vision::recorded::FramesError),
    #[error(transparent)]
    Calibration(#[from] vision::calibrate::CalibrationError),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// `Err(Error::Request(format!(…)))`.
macro_rules! refuse {
    ($($arg:tt)*) => {
        return Err($crate::Error::Request(format!($($arg)*)))
    };
}
pub(crate) use refuse;

/// Reads a text file, naming it when it cannot be read.
pub(crate) fn read_text(path: &Path, what: &'static str) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::File {
        path: path.to_path_buf(),
        what,
        source,
    })
}

/// Writes a file (and the folders above it), naming it when it cannot be written.
pub(crate) fn write_file(path: &Path, contents: impl AsRef<[u8]>) -> Result<()> {
    if let Some(dir) = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty() && !d.exists())
    {
        std::fs::create_dir_all(dir).map_err(|source| Error::File {
            path: dir.to_path_buf(),
            what: "cannot create the folder",
            source,
        })?;
    }
    std::fs::write(path, contents).map_err(|source| Error::File {
        path: path.to_path_buf(),
        what: "cannot write",
        source,
    })
}

/// Loads a block map.
pub(crate) fn load_block(path: &Path) -> Result<scenes::Block> {
    Ok(scenes::Block::load(path)?)
}

/// Reads a JSON file into `T`, naming the line and column of what is wrong.
pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> Result<T> {
    let text = read_text(path, "cannot read")?;
    serde_json::from_str(&text).map_err(|e| Error::Content {
        path: path.to_path_buf(),
        message: format!(
            "line {}, column {}: not valid {what}: {e}",
            e.line(),
            e.column()
        ),
    })
}

/// An error and its causes, each said once (the CLI's and the console's words for any
/// error): a library error's message often ends with its source's already (`file: cannot
/// write: No such file or directory`), and printing the whole chain would say it twice.
pub fn in_words(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = String::new();
    let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(c) = cause {
        let words = c.to_string();
        if !text.contains(&words) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&words);
        }
        cause = c.source();
    }
    text
}
