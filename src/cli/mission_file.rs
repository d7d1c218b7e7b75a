//! The mission file named on the command line, read once: which kind of mission it is, the
//! validated mission, and the text `rangedock run` records in its step log.

use std::path::{Path, PathBuf};

use rangedock::mission::Mission;
use rangedock::report::formation::FormationFile;

use super::Error;

/// A mission file's bytes, or why they could not be read.
pub struct MissionFile {
    path: PathBuf,
    contents: std::io::Result<Vec<u8>>,
}

impl MissionFile {
    /// Reads the file at `path` (a read error is reported when the mission is asked for).
    pub fn read(path: &Path) -> Self {
        Self {
            path: path.to_owned(),
            contents: std::fs::read(path),
        }
    }

    /// The file as a formation mission, if it is one (`[mission] mode = "formation"`).
    pub fn formation(&self) -> Option<FormationFile> {
        let text = self.contents.as_ref().ok()?;
        let text = std::str::from_utf8(text).ok()?;
        FormationFile::if_formation(&self.path, text)
    }

    /// The validated docking mission with `overrides` applied; invalid when it does not load.
    pub fn docking(&self, overrides: &[String]) -> Result<Mission, Error> {
        match &self.contents {
            Ok(contents) => Mission::load_read_with_overrides(&self.path, contents, overrides),
            // The loader names what is wrong with a file that cannot be read.
            Err(_) => Mission::load_with_overrides(&self.path, overrides),
        }
        .map_err(Error::invalid)
    }

    /// The file's text, as recorded in the step log's header.
    pub fn text(&self) -> Result<String, Error> {
        let named = |e: std::io::Error| Error::Invalid(format!("{}: {e}", self.path.display()));
        match &self.contents {
            Ok(contents) => String::from_utf8(contents.clone()).map_err(|_| {
                named(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    "stream did not contain valid UTF-8",
                ))
            }),
            Err(e) => Err(named(std::io::Error::new(e.kind(), e.to_string()))),
        }
    }
}
